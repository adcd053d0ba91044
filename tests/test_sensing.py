"""Simulated IMUs, seeded noise, the EKF StateEstimator and the sensing configs' checks."""

import dataclasses

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_pfl.checks import Checker, ConfigError
from drake_pfl.model import PLATFORM_BODY, add_mechanism
from drake_pfl.scenario import Scenario, ScenarioError, load_scenario
from drake_pfl.studies.simulate import simulate
from drake_pfl.systems.platform_actuation import MakePlatformActuation
from drake_pfl.systems.sensors import ImuConfig, SensorNoise, SensorsConfig, add_imus, add_magnetometer
from drake_pfl.systems.state_estimator import EstimatorConfig, StateEstimator, build_model

G = 9.81


def add_plant_and_actuation(builder, scenario=None):
    """The nominal continuous plant with its actuation (input `wrench`)."""
    scenario = scenario or Scenario()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, scenario.mechanism)
    plant.Finalize()
    actuation = builder.AddSystem(MakePlatformActuation(plant, scenario.mechanism))
    builder.Connect(plant.get_body_poses_output_port(), actuation.GetInputPort("body_poses"))
    builder.Connect(actuation.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    return plant, actuation


def imu_diagram(sensors, *, with_noise=False):
    builder = DiagramBuilder()
    plant, actuation = add_plant_and_actuation(builder)
    builder.ExportInput(actuation.GetInputPort("wrench"), "wrench")
    port, channels = add_imus(builder, plant, sensors, with_noise=with_noise)
    builder.ExportOutput(port, "y")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.GetInputPort("wrench").FixValue(context, np.zeros(3))
    return diagram, context, plant, [f"{c.imu}_{c.kind}" for c in channels]


def reading(diagram, context, names, name):
    i = names.index(name)
    return diagram.GetOutputPort("y").Eval(context)[3 * i : 3 * i + 3]


def test_accelerometers_at_rest_read_plus_g_along_up():
    diagram, context, plant, names = imu_diagram(SensorsConfig(noise="none"))
    np.testing.assert_allclose(reading(diagram, context, names, "platform_accelerometer"), [0, 0, G], atol=1e-12)
    np.testing.assert_allclose(reading(diagram, context, names, "load_accelerometer"), [0, 0, G], atol=1e-12)


def test_accelerometer_mounting_rotation_rotates_the_reading():
    # Mounted rolled by +90 deg about the body x: the sensor's y axis is the body's z (up).
    sensors = SensorsConfig(
        noise="none", platform_imu=dataclasses.replace(SensorsConfig().platform_imu, rpy=[np.pi / 2, 0, 0])
    )
    diagram, context, plant, names = imu_diagram(sensors)
    np.testing.assert_allclose(reading(diagram, context, names, "platform_accelerometer"), [0, G, 0], atol=1e-12)


def test_gyroscopes_read_the_body_rates_of_a_known_motion():
    diagram, context, plant, names = imu_diagram(SensorsConfig(noise="none"))
    plant_context = plant.GetMyMutableContextFromRoot(context)
    # At q = 0: a yaw rate spins platform and load about z; a rate of q4 swings the load
    # about the platform's x.
    plant.SetVelocities(plant_context, [0.0, 0.0, 0.5, -0.2, 0.0])
    np.testing.assert_allclose(reading(diagram, context, names, "platform_gyroscope"), [0, 0, 0.5], atol=1e-12)
    np.testing.assert_allclose(reading(diagram, context, names, "load_gyroscope"), [-0.2, 0, 0.5], atol=1e-12)


def test_magnetometer_reads_the_field_rotated_by_the_yaw():
    sensors = SensorsConfig(noise="none")
    diagram, context, plant, names = imu_diagram(sensors)
    psi = 0.7
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), [0, 0, psi, 0, 0])
    m_W = np.array(sensors.magnetic_field_W)
    c, s = np.cos(psi), np.sin(psi)
    expected = np.array([c * m_W[0] + s * m_W[1], -s * m_W[0] + c * m_W[1], m_W[2]])  # Rz(psi)^T m_W
    np.testing.assert_allclose(reading(diagram, context, names, "platform_magnetometer"), expected, atol=1e-12)


def magnetometer_diagram(X_BS, m_W):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, Scenario().mechanism)
    plant.Finalize()
    body = plant.GetBodyByName(PLATFORM_BODY)
    sensor = add_magnetometer(builder, plant, body, X_BS, m_W, name="magnetometer")
    builder.ExportOutput(sensor.get_output_port(), "m_S")
    return builder.Build(), plant, body


def test_magnetometer_is_exactly_the_field_in_the_sensor_frame_at_any_pose_and_motion():
    """m_S = R_SW m_W, bit for bit as the rotation R_SW = (R_WB R_BS)^T applied to m_W
    (what the former Python Magnetometer computed), whatever the bodies' velocities."""
    m_W = np.array([21.0, 0.0, -43.0])
    X_BS = RigidTransform(RollPitchYaw([0.3, -0.2, 0.9]), [0.1, 0.2, 0.05])
    diagram, plant, body = magnetometer_diagram(X_BS, m_W)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    rng = np.random.default_rng(7)
    for _ in range(50):
        plant.SetPositions(plant_context, rng.uniform(-3.0, 3.0, 5))
        plant.SetVelocities(plant_context, rng.uniform(-5.0, 5.0, 5))  # must not matter
        R_WS = body.EvalPoseInWorld(plant_context).rotation().multiply(X_BS.rotation())
        m_S = diagram.GetOutputPort("m_S").Eval(context)
        np.testing.assert_array_equal(m_S, R_WS.inverse().multiply(m_W))
        # and, independently, the numpy transpose: same up to rounding
        np.testing.assert_allclose(m_S, R_WS.matrix().T @ m_W, rtol=0, atol=1e-12)


def test_magnetometer_autodiff_gradient_matches_finite_differences():
    m_W = np.array([21.0, 0.0, -43.0])
    X_BS = RigidTransform(RollPitchYaw([0.0, 0.4, -0.5]), [0.0, 0.0, 0.1])
    diagram, _, _ = magnetometer_diagram(X_BS, m_W)
    ad = diagram.ToAutoDiffXd()
    ad_context = ad.CreateDefaultContext()
    q = np.array([0.2, -0.3, 0.7, 0.1, -0.2])
    ad.GetSubsystemByName("plant").SetPositions(
        ad.GetSubsystemByName("plant").GetMyMutableContextFromRoot(ad_context), InitializeAutoDiff(q).ravel()
    )
    J = ExtractGradient(ad.GetOutputPort("m_S").Eval(ad_context))
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")

    def m_S(qq):
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), qq)
        return diagram.GetOutputPort("m_S").Eval(context).copy()

    h = 1e-6
    J_fd = np.column_stack([(m_S(q + h * e) - m_S(q - h * e)) / (2 * h) for e in np.eye(5)])
    assert np.abs(J_fd).max() > 1.0  # the field does turn with the joints
    np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-6)


def measurement_noise(seed, samples=20):
    """The noise realization of the datasheet IMUs at rest: noisy minus clean readings at
    the 1 kHz samples, seeded like the closed loop (Diagram.SetRandomContext)."""
    sensors = SensorsConfig()
    noisy, context, _, _ = imu_diagram(sensors, with_noise=True)
    noisy.SetRandomContext(context, RandomGenerator(seed))
    clean, clean_context, _, _ = imu_diagram(sensors)
    simulator = Simulator(noisy, context)
    readings = []
    for k in range(samples):
        simulator.AdvanceTo(k * 1e-3 + 5e-4)
        readings.append(noisy.GetOutputPort("y").Eval(context) - clean.GetOutputPort("y").Eval(clean_context))
    return np.array(readings)


def test_same_seed_same_noise_other_seed_other_noise():
    a, b, c = measurement_noise(3), measurement_noise(3), measurement_noise(4)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3
    # and it is noise of the datasheet size on the accelerometer at rest (sigma 0.066)
    assert 0.02 < np.std(a[:, 0]) < 0.2


def test_white_noise_bias_and_bias_walk_land_on_their_own_channels():
    """Each channel gets its own terms, and only those: a constant bias exactly, white noise of
    its standard deviation, a bias walk whose increments have its size, none at all exactly the
    clean reading (the terms of every channel are summed by one Adder)."""
    T, sigma_walk, bias = 1e-3, 0.01, [0.1, -0.2, 0.3]
    sensors = SensorsConfig(
        platform_imu=ImuConfig(
            accelerometer=SensorNoise(white_std=0.066, bias=bias),
            gyroscope=SensorNoise(bias_random_walk=sigma_walk),
            magnetometer=SensorNoise(),
        ),
        load_imu=ImuConfig(accelerometer=SensorNoise(bias=[-0.5, 0.0, 0.5]), gyroscope=SensorNoise(white_std=0.0039)),
    )
    noisy, context, _, names = imu_diagram(sensors, with_noise=True)
    noisy.SetRandomContext(context, RandomGenerator(5))
    clean, clean_context, _, _ = imu_diagram(sensors)
    simulator = Simulator(noisy, context)
    noise = []
    for k in range(400):
        simulator.AdvanceTo(k * T + T / 2)
        noise.append(noisy.GetOutputPort("y").Eval(context) - clean.GetOutputPort("y").Eval(clean_context))
    noise = np.array(noise).reshape(400, len(names), 3)
    channel = {name: noise[:, i] for i, name in enumerate(names)}
    np.testing.assert_array_equal(channel["platform_magnetometer"], 0.0)
    np.testing.assert_allclose(channel["load_accelerometer"], np.tile([-0.5, 0.0, 0.5], (400, 1)), rtol=0, atol=1e-15)
    white = channel["platform_accelerometer"] - bias
    assert np.abs(white.mean(axis=0)).max() < 0.02 and 0.055 < white.std() < 0.077
    assert 0.0033 < channel["load_gyroscope"].std() < 0.0046
    # Between sample midpoints the walk integrates half of two held samples: std sigma sqrt(T / 2).
    steps = np.diff(channel["platform_gyroscope"], axis=0)
    assert 0.85 < steps.std() / (sigma_walk * np.sqrt(T / 2)) < 1.15
    assert np.abs(channel["platform_gyroscope"][0]).max() < 5 * sigma_walk * np.sqrt(T)


def test_paper_noise_preset_is_unit_variance_on_the_accelerometers():
    imus = SensorsConfig(noise="paper").effective_imus()
    assert imus["platform"].accelerometer.white_std == 1.0 and imus["load"].accelerometer.white_std == 1.0
    assert imus["platform"].gyroscope.white_std == SensorsConfig().platform_imu.gyroscope.white_std


PERIOD = 1e-3


def make_estimator(config=None, x0=None):
    sensors = SensorsConfig()
    model = build_model(lambda b: add_plant_and_actuation(b), sensors)
    x0 = np.concatenate(([0.1, 0.2, 0.4, -0.1, -0.2], np.zeros(5))) if x0 is None else x0
    return StateEstimator(model, sensors, config or EstimatorConfig(), period=PERIOD, x0=x0), x0


def test_estimator_state_accessors_and_stored_outputs():
    estimator, x0 = make_estimator()
    context = estimator.CreateDefaultContext()
    np.testing.assert_array_equal(estimator.get_estimate(context), x0)
    np.testing.assert_array_equal(estimator.get_estimate_output_port().Eval(context), x0)
    P0 = np.diag([0.1**2] * 10)
    np.testing.assert_array_equal(estimator.get_covariance(context), P0)
    assert estimator.get_sample_index(context) == 0 and estimator.get_skipped_samples(context) == 0
    x1, P1 = x0 + 0.01, 2 * P0
    estimator.set_estimate(context, x1, P1)
    estimator.set_sample_index(context, 7)
    np.testing.assert_array_equal(estimator.get_estimate(context), x1)
    np.testing.assert_array_equal(estimator.get_covariance_output_port().Eval(context), P1.ravel())
    assert estimator.get_sample_index(context) == 7
    # the getters copy: changing what they return does not change the context
    estimator.get_estimate(context)[:] = 0
    np.testing.assert_array_equal(estimator.get_estimate(context), x1)


def test_missing_or_non_finite_samples_are_skipped_and_counted():
    estimator, x0 = make_estimator()
    context = estimator.CreateDefaultContext()
    n_y = estimator.get_measurement_input_port().size()
    y = np.full(n_y, np.nan)
    estimator.get_measurement_input_port().FixValue(context, y)
    estimator.get_wrench_input_port().FixValue(context, np.zeros(3))
    P0 = estimator.get_covariance(context)
    # k = 0: no prediction, every channel missing -> no update at all
    np.testing.assert_array_equal(estimator.get_state_output_port().Eval(context), x0)
    assert estimator.get_skipped_samples_output_port().Eval(context)[0] == 0  # stored count so far
    step = estimator.eval_step(context)
    assert step.skipped_samples == 5  # five 3-axis channels were due and skipped
    assert step.sample_index == 1 and step.jacobian_basis is not None  # k = 0 refreshes
    np.testing.assert_array_equal(step.P, P0)
    # One good channel among bad ones is used; the others are still counted.
    y_good = y.copy()
    y_good[0:3] = [0.0, 0.0, G]
    estimator.get_measurement_input_port().FixValue(context, y_good)
    step = estimator.eval_step(context)
    assert step.skipped_samples == 4
    assert np.trace(step.P) < np.trace(P0) - 1e-3  # the accelerometer was used


def test_prediction_is_heun_with_the_reused_jacobian_basis():
    """With no readings, two samples (t = 0, T) give x̂_1 = Heun step of f from x0 under
    u, and P_1 = F P_0 F^T + Q, F = I + T A(x0, u) from the basis refreshed at k = 0 (at
    x0) and reused at k = 1; f and A from an independent model, A by central
    differences."""
    config = EstimatorConfig()
    estimator, x0 = make_estimator(config)
    context = estimator.CreateDefaultContext()
    u = np.array([30.0, -20.0, 5.0])
    estimator.get_measurement_input_port().FixValue(context, np.full(15, np.nan))
    estimator.get_wrench_input_port().FixValue(context, u)
    Simulator(estimator, context).AdvanceTo(1.5 * PERIOD)
    assert estimator.get_sample_index(context) == 2 and estimator.get_skipped_samples(context) == 10

    builder = DiagramBuilder()
    plant, actuation = add_plant_and_actuation(builder)
    builder.ExportInput(actuation.GetInputPort("wrench"), "wrench")
    model = builder.Build()
    model_context = model.CreateDefaultContext()
    model.GetInputPort("wrench").FixValue(model_context, u)

    def f(x):
        model_context.SetContinuousState(x)
        return model.EvalTimeDerivatives(model_context).CopyToVector()

    k1 = f(x0)
    x1 = x0 + PERIOD / 2 * (k1 + f(x0 + PERIOD * k1))
    np.testing.assert_allclose(estimator.get_estimate(context), x1, rtol=0, atol=1e-14)
    h = 1e-6
    A = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(10)])
    F = np.eye(10) + PERIOD * A
    Q = np.diag([config.process_std_q**2] * 5 + [config.process_std_v**2] * 5)
    P0 = np.diag([0.1**2] * 10)
    P1 = F @ P0 @ F.T + Q
    np.testing.assert_allclose(estimator.get_covariance(context), P1, rtol=0, atol=1e-11)
    assert np.abs(P1 - P0 - Q).max() > 1e-5  # the prediction does move P


def test_compiled_update_equals_the_numpy_path():
    """The compiled update (numba) against the numpy path on the same stored state and
    inputs: at k = 0 (refresh, no prediction), k = 1 (prediction, reused basis) and after
    a stored non-diagonal P, with finite readings of every channel; to rounding."""
    from drake_pfl.systems.state_estimator import compiled_ekf_kernel

    if compiled_ekf_kernel() is None:
        pytest.skip("numba not available (or DRAKE_PFL_NO_NUMBA)")
    rng = np.random.default_rng(3)
    u = np.array([1900.0, 40.0, -15.0])
    diagram, diagram_context, plant, _ = imu_diagram(SensorsConfig())
    diagram.GetInputPort("wrench").FixValue(diagram_context, u)
    x_true = np.concatenate(([0.1, 0.2, 0.4, -0.1, -0.2], [0.05, -0.1, 0.2, 0.1, 0.0]))
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(diagram_context), x_true)
    y = diagram.GetOutputPort("y").Eval(diagram_context) + 0.01 * rng.normal(size=15)  # noisy readings
    A = rng.normal(size=(10, 10)) * 0.05
    P = A @ A.T + np.diag([0.01] * 10)
    steps = {}
    for compiled in (False, True):
        estimator, x0 = make_estimator()
        context = estimator.CreateDefaultContext()
        estimator.get_measurement_input_port().FixValue(context, y)
        estimator.get_wrench_input_port().FixValue(context, u)
        assert estimator.use_compiled_kernel() if compiled else not estimator.evaluates_compiled()
        steps[compiled] = [estimator.eval_step(context)]  # k = 0: refresh, no prediction
        Simulator(estimator, context).AdvanceTo(0.5 * PERIOD)  # stores it (and the basis)
        estimator.set_estimate(context, x0 + 0.01, P)
        steps[compiled].append(estimator.eval_step(context))  # k = 1: prediction, reused basis
        assert steps[compiled][-1].jacobian_basis is None
    assert np.abs(steps[False][1].x_hat - (x0 + 0.01)).max() > 1e-3  # the update moved the estimate
    for numpy_step, compiled_step in zip(steps[False], steps[True]):
        # S^-1 by elimination instead of Eigen's inverse: rounding, amplified by cond(S)
        # (1.5e8 at k = 0, P = 0.01 I against the gyroscopes' R = 1.5e-5) to some 1e-13.
        np.testing.assert_allclose(compiled_step.x_hat, numpy_step.x_hat, rtol=0, atol=1e-11)
        scale = np.abs(numpy_step.P).max()
        np.testing.assert_allclose(compiled_step.P, numpy_step.P, rtol=0, atol=1e-10 * scale)
        assert compiled_step.sample_index == numpy_step.sample_index and compiled_step.skipped_samples == 0


def test_compiled_update_in_the_loop_equals_the_numpy_path(monkeypatch):
    """0.3 s of the closed loop on estimated state with the compiled update from the
    first sample against the numpy path throughout: the same estimates to rounding. (f, h and
    the Jacobians stay on the model diagram here: the chain model's own in-loop check is in
    tests/test_chain_model.py; from the first sample its finite-difference basis would meet the
    gain's sensitivity at k = 0, see above.)"""
    import drake_pfl.builder as builder
    from drake_pfl.systems import state_estimator

    if state_estimator.compiled_ekf_kernel() is None:
        pytest.skip("numba not available (or DRAKE_PFL_NO_NUMBA)")
    monkeypatch.setattr(builder, "MakeEstimatorChainModel", lambda model, scenario: None)
    runs = {}
    for after in (10**9, 1):
        monkeypatch.setattr(state_estimator, "COMPILE_AFTER_SAMPLES", after)
        runs[after] = observed_run(0.3)
    e_numpy, e_compiled = runs[10**9].estimation.x_hat, runs[1].estimation.x_hat
    assert np.abs(e_numpy[-1] - e_numpy[0]).max() > 1e-3  # the estimate moved
    np.testing.assert_allclose(e_compiled, e_numpy, rtol=0, atol=1e-12)
    np.testing.assert_allclose(runs[1].q, runs[10**9].q, rtol=0, atol=1e-12)


def observed_run(t_final, *, initial_error=0.1, seed=0, **estimator):
    s = Scenario(feedback="observed", random_seed=seed)
    s.initial_state.q = [0.1, 0.2, 0.4, -0.1, -0.2]
    s.estimator.initial_q = list(np.array(s.initial_state.q) + initial_error)
    for k, v in estimator.items():
        setattr(s.estimator, k, v)
    return simulate(scenario=s, t_final=t_final)


def test_ekf_converges_from_a_wrong_initial_estimate():
    r = observed_run(3.0)
    e = r.estimation_error()
    assert np.abs(e[0, :5]).max() > 0.05  # it did start wrong
    # After 1 s the error is set by the sensor noise: the accelerometers' 0.066 m/s^2
    # (about 7 mrad of tilt per sample), averaged by the filter over many samples.
    assert np.abs(e[1000:, :5]).max() < 5e-3
    assert np.abs(e[1000:, 5:]).max() < 2e-2
    assert r.estimation.skipped_samples == 0


@pytest.mark.slow
def test_ekf_is_consistent_nees_inside_the_chi_square_interval():
    """Normalized estimation error squared e^T P^-1 e, sampled every 0.5 s after the
    initial transient over 4 seeds (samples far enough apart to be nearly independent):
    its average must lie in the two-sided 99 % interval of chi^2(10 N) / N."""
    nees = []
    for seed in range(4):
        r = observed_run(6.0, seed=seed, initial_error=0.0)
        e = r.estimation_error()
        for t in np.arange(1.5, 6.0, 0.5):
            j = int(np.argmin(np.abs(r.estimation.P_t - t)))
            i = int(round(r.estimation.P_t[j] * 1000))
            nees.append(e[i] @ np.linalg.solve(r.estimation.P[j], e[i]))
    N, dof = len(nees), 10
    # chi^2(k) quantiles by the Wilson-Hilferty approximation (k = 360 here)
    k = dof * N
    lo, hi = (k * (1 - 2 / (9 * k) + z * np.sqrt(2 / (9 * k))) ** 3 / N for z in (-2.576, 2.576))
    assert lo < np.mean(nees) < hi, (np.mean(nees), lo, hi)


@pytest.mark.slow
def test_closed_loop_on_estimated_state_converges(diagrams_dir):
    s = load_scenario(diagrams_dir / "case_a_estimated.yaml")
    r = simulate(scenario=s, t_final=15.0)
    assert not r.diverged, r.reason
    e = r.estimation_error()
    rms = np.sqrt(np.mean(e[-5000:, :5] ** 2, axis=0))
    # The loop acts on the estimate: at rest it can be no better than the estimate's
    # noise (RMS about 0.3 mrad here) and should be no worse than a few times it.
    assert np.abs(r.q[-5000:]).max() < max(5 * rms.max(), 1e-3)
    assert np.abs(r.q[0]).max() >= 0.2
    summary = r.summary()
    assert len(summary["estimation_rms"]["q_rad"]) == 5 and summary["skipped_samples"] == 0


# The configs' own checks (Checker), field paths as a scenario file names them.


def check_sensors(sensors, *, rate=1000.0, needs_estimator=True):
    sensors.check(Checker("test").at("sensors"), controller_rate_hz=rate, needs_estimator=needs_estimator)


def check_estimator(estimator, *, num_joints=5, num_measurements=15):
    estimator.check(Checker("test").at("estimator"), num_joints=num_joints, num_measurements=num_measurements)


def test_default_sensing_configs_pass_their_checks():
    check_sensors(SensorsConfig())
    check_estimator(EstimatorConfig())
    check_sensors(SensorsConfig(load_imu=ImuConfig(rate_hz=250.0)))  # divides 1 kHz


def test_imu_rate_must_divide_the_estimator_rate_only_with_an_estimator():
    sensors = SensorsConfig(load_imu=ImuConfig(rate_hz=300.0))
    with pytest.raises(
        ConfigError,
        match=(
            r"^test: field 'sensors.load_imu.rate_hz' must divide controller.rate_hz = 1000 "
            r"\(the estimator's rate\), got 300$"
        ),
    ):
        check_sensors(sensors)
    check_sensors(sensors, needs_estimator=False)
    with pytest.raises(
        ConfigError, match=r"'sensors.platform_imu.rate_hz' must divide controller.rate_hz = 1000 .*got 2000"
    ):
        check_sensors(SensorsConfig(platform_imu=ImuConfig(rate_hz=2000.0)))


@pytest.mark.parametrize(
    "sensors, match",
    [
        (SensorsConfig(noise="loud"), r"'sensors.noise' is 'loud'; allowed values: datasheet, paper, none"),
        (SensorsConfig(magnetic_field_W=[1.0, 2.0]), r"'sensors.magnetic_field_W' has 2 entries"),
        (
            SensorsConfig(platform_imu=ImuConfig(xyz=[0.0, float("nan"), 0.0])),
            r"'sensors.platform_imu.xyz' has a non-finite entry",
        ),
        (SensorsConfig(load_imu=ImuConfig(rpy=[0.0])), r"'sensors.load_imu.rpy' has 1 entries"),
        (SensorsConfig(load_imu=ImuConfig(rate_hz=0.0)), r"'sensors.load_imu.rate_hz' must be"),
        (
            SensorsConfig(platform_imu=ImuConfig(gyroscope=SensorNoise(white_std=-1.0))),
            r"'sensors.platform_imu.gyroscope.white_std' must be zero or positive, got -1.0",
        ),
        (
            SensorsConfig(platform_imu=ImuConfig(magnetometer=SensorNoise(bias_random_walk=-0.1))),
            r"'sensors.platform_imu.magnetometer.bias_random_walk' must be zero or positive",
        ),
        (
            SensorsConfig(load_imu=ImuConfig(accelerometer=SensorNoise(bias=[0.0, 0.0]))),
            r"'sensors.load_imu.accelerometer.bias' has 2 entries",
        ),
        (
            SensorsConfig(load_imu=ImuConfig(accelerometer=SensorNoise(white_std=float("inf")))),
            r"'sensors.load_imu.accelerometer.white_std' must be a finite number",
        ),
    ],
)
def test_bad_sensor_fields(sensors, match):
    with pytest.raises(ConfigError, match=match):
        check_sensors(sensors)


SPD = (np.eye(10) * 2).tolist()


@pytest.mark.parametrize(
    "config, match",
    [
        (EstimatorConfig(initial_q=[0.0] * 4), r"'estimator.initial_q' has 4 entries; the 5-joint model needs 5"),
        (
            EstimatorConfig(initial_v=[0.0, 0.0, 0.0, 0.0, float("nan")]),
            r"'estimator.initial_v' has a non-finite entry",
        ),
        (EstimatorConfig(initial_std_q=0.0), r"'estimator.initial_std_q' must be"),
        (EstimatorConfig(process_std_v=-1e-3), r"'estimator.process_std_v' must be"),
        (EstimatorConfig(jacobian_period=0), r"'estimator.jacobian_period' must be at least 1, got 0"),
        (EstimatorConfig(jacobian_period=2.5), r"'estimator.jacobian_period' must be an integer"),
        (
            EstimatorConfig(process_covariance=[[1, 0], [0, 1]]),
            r"'estimator.process_covariance' must be a 10 x 10 matrix",
        ),
        (
            EstimatorConfig(initial_covariance=(np.eye(10) + np.triu(np.ones((10, 10)), 1) * 0.1).tolist()),
            r"'estimator.initial_covariance' is not symmetric",
        ),
        (
            EstimatorConfig(initial_covariance=(-np.eye(10)).tolist()),
            r"'estimator.initial_covariance' is not positive definite",
        ),
        (EstimatorConfig(measurement_covariance=SPD), r"'estimator.measurement_covariance' must be a 15 x 15 matrix"),
    ],
)
def test_bad_estimator_fields(config, match):
    with pytest.raises(ConfigError, match=match):
        check_estimator(config)


def test_estimator_covariances_of_the_right_size_pass():
    check_estimator(
        EstimatorConfig(initial_covariance=SPD, process_covariance=SPD, measurement_covariance=np.eye(15).tolist())
    )


@pytest.mark.parametrize(
    "text, match",
    [
        (
            "estimator:\n  process_covariance: [[1, 0], [0, 1]]\n",
            r"'estimator.process_covariance' must be a 10 x 10 matrix",
        ),
        ("estimator:\n  jacobian_period: 0\n", r"'estimator.jacobian_period' must be at least 1"),
        ("sensors:\n  noise: loud\n", r"'sensors.noise' is 'loud'; allowed values: datasheet, paper, none"),
        (
            "feedback: estimated\nsensors:\n  load_imu:\n    rate_hz: 300\n",
            r"'sensors.load_imu.rate_hz' must divide controller.rate_hz",
        ),
        (
            "sensors:\n  platform_imu:\n    gyroscope:\n      white_std: -1\n",
            r"'sensors.platform_imu.gyroscope.white_std' must be zero or positive",
        ),
    ],
)
def test_bad_estimator_and_sensor_fields_in_a_scenario_file(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path)
