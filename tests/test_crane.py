"""The crane (docs/crane.md): the trolley URDF against the fixed model, the base-acceleration
feed-forward, swing modes against a hand-worked linearization, ZV/ZVD shapers, the trolley
command, the drive, the config rules, the move KPIs, shaped against unshaped moves; the transport
study: shipped scenarios, bad fields, poles, Meshcat, play's trolley buttons, the study's rows and
the feed-forward in a constant-acceleration move."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_pfl.checks import Checker, ConfigError
from drake_pfl.model import PlantParameters, get_mechanism, make_plant
from drake_pfl.scenario import ScenarioError, load_scenario
from drake_pfl.studies.crane import (
    CRANE_CASES,
    CRANE_SCENARIOS,
    chain_load_swing,
    crane_move,
    crane_poles,
    crane_study,
    load_swing,
    move_kpis,
    simulate_passive_move,
    trolley_command,
)
from drake_pfl.systems.crane import (
    SUSPENDED_JOINTS,
    TROLLEY_JOINTS,
    AddCraneDrive,
    AddJointStateSelector,
    CraneConfig,
    InputShaping,
    MakeTrolleyCommand,
    SwingMode,
    TrolleyMove,
    base_acceleration_generalized_forces,
    design_shaper,
    make_crane_plant,
    oscillatory_modes,
    plumb_equilibrium,
    swing_modes,
    zv_shaper,
    zvd_shaper,
)

FIXED = get_mechanism("suspended_platform")
# docs/conventions.md, section 3, nominal set (typed here on purpose: the test checks the plant).
G = 9.81
M_P, M_L, I_XX = 4.06, 1.4, 0.0646
L1, L2, M_C1, M_C2 = 1.5, 0.75, 0.15, 0.1


@pytest.fixture(scope="module")
def plants():
    crane = make_crane_plant()
    fixed = make_plant(FIXED)
    return crane, crane.CreateDefaultContext(), fixed, fixed.CreateDefaultContext()


def indices(plant, joints):
    """(position indices, velocity indices) of single-DOF joints, by name."""
    return (
        [plant.GetJointByName(j).position_start() for j in joints],
        [plant.GetJointByName(j).velocity_start() for j in joints],
    )


def set_crane_state(crane, context, q5, v5, q_t, v_t):
    x = np.zeros(crane.num_multibody_states())
    nq = crane.num_positions()
    for joints, q, v in ((SUSPENDED_JOINTS, q5, v5), (TROLLEY_JOINTS, q_t, v_t)):
        iq, iv = indices(crane, joints)
        x[iq] = q
        x[[nq + i for i in iv]] = v
    crane.SetPositionsAndVelocities(context, x)


# 1. The URDF variant.


def test_crane_urdf_keeps_the_fixed_models_bodies_joints_and_frames(plants):
    crane, cc, fixed, fc = plants
    for index in fixed.GetBodyIndices(fixed.GetModelInstanceByName("suspended_platform")):
        body = fixed.get_body(index)
        twin = crane.GetBodyByName(body.name())
        np.testing.assert_array_equal(
            twin.CalcSpatialInertiaInBodyFrame(cc).CopyToFullMatrix6(),
            body.CalcSpatialInertiaInBodyFrame(fc).CopyToFullMatrix6(),
        )
    for name in SUSPENDED_JOINTS:
        a, b = fixed.GetJointByName(name), crane.GetJointByName(name)
        assert (a.parent_body().name(), a.child_body().name()) == (b.parent_body().name(), b.child_body().name())
    assert crane.GetJointByName("crane_weld").parent_body().name() == "trolley"
    assert crane.HasFrameNamed("wrench_frame")
    # The drive's actuators, one per prismatic trolley joint along world x, world y.
    assert sorted(crane.get_joint_actuator(i).joint().name() for i in crane.GetJointActuatorIndices()) == list(
        TROLLEY_JOINTS
    )
    np.testing.assert_array_equal(crane.GetJointByName("trolley_x").translation_axis(), [1, 0, 0])
    np.testing.assert_array_equal(crane.GetJointByName("trolley_y").translation_axis(), [0, 1, 0])
    assert crane.GetBodyByName("trolley").default_mass() == 300.0


def test_with_the_trolley_still_the_chain_has_the_fixed_models_dynamics(plants):
    """M, C v and g of q1..q5 of the crane (trolley anywhere, at rest) equal the fixed model's."""
    crane, cc, fixed, fc = plants
    rng = np.random.default_rng(7)
    iq_f, iv_f = indices(fixed, SUSPENDED_JOINTS)
    _, iv_c = indices(crane, SUSPENDED_JOINTS)
    for _ in range(10):
        q, v = rng.uniform(-1.2, 1.2, 5), rng.uniform(-2, 2, 5)
        set_crane_state(crane, cc, q, v, rng.uniform(-5, 5, 2), np.zeros(2))
        fixed.SetPositions(fc, q)
        fixed.SetVelocities(fc, v)
        M_c = crane.CalcMassMatrix(cc)[np.ix_(iv_c, iv_c)]
        np.testing.assert_allclose(M_c, fixed.CalcMassMatrix(fc)[np.ix_(iv_f, iv_f)], rtol=0, atol=1e-12)
        np.testing.assert_allclose(crane.CalcBiasTerm(cc)[iv_c], fixed.CalcBiasTerm(fc)[iv_f], rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            crane.CalcGravityGeneralizedForces(cc)[iv_c],
            fixed.CalcGravityGeneralizedForces(fc)[iv_f],
            rtol=0,
            atol=1e-12,
        )


def test_free_swing_with_the_trolley_locked_follows_the_fixed_model(plants):
    crane, _, fixed, _ = plants
    q0, t_final = np.array([0.3, -0.2, 0.5, 0.4, -0.3]), 3.0

    def swing(plant, setup):
        context = plant.CreateDefaultContext()
        if plant.num_actuators():
            plant.get_actuation_input_port().FixValue(context, np.zeros(plant.num_actuators()))
        setup(context)
        simulator = Simulator(plant, context)
        simulator.get_mutable_integrator().set_target_accuracy(1e-10)
        simulator.AdvanceTo(t_final)
        return context

    def lock_trolley(context):
        set_crane_state(crane, context, q0, np.zeros(5), [2.0, -1.0], np.zeros(2))
        for name in TROLLEY_JOINTS:
            crane.GetJointByName(name).Lock(context)

    cc = swing(crane, lock_trolley)
    fc = swing(fixed, lambda context: fixed.SetPositions(context, q0))
    iq, _ = indices(crane, SUSPENDED_JOINTS)
    np.testing.assert_allclose(crane.GetPositions(cc)[iq], fixed.GetPositions(fc), rtol=0, atol=1e-7)
    np.testing.assert_array_equal(crane.GetPositions(cc)[indices(crane, TROLLEY_JOINTS)[0]], [2.0, -1.0])
    assert np.abs(fixed.GetPositions(fc) - q0).max() > 0.1  # it did swing


# 4. The feed-forward of the suspension point's acceleration.


def test_base_acceleration_term_reproduces_the_crane_plants_accelerations(plants):
    """Trolley driven exactly at acceleration a (any speed): the crane's q1..q5 accelerations
    equal the fixed model's with the extra generalized force tau_a = -m J_com^T a."""
    crane, cc, fixed, fc = plants
    rng = np.random.default_rng(3)
    _, iv_c = indices(crane, SUSPENDED_JOINTS)
    _, iv_t = indices(crane, TROLLEY_JOINTS)
    for _ in range(10):
        q, v = rng.uniform(-1.2, 1.2, 5), rng.uniform(-2, 2, 5)
        a_t = rng.uniform(-3, 3, 2)
        set_crane_state(crane, cc, q, v, rng.uniform(-5, 5, 2), rng.uniform(-2, 2, 2))
        M = crane.CalcMassMatrix(cc)
        h = crane.CalcBiasTerm(cc) - crane.CalcGravityGeneralizedForces(cc)
        # The chain's rows with no joint torque: M_cc vdot_c + M_ct a_t + h_c = 0.
        vdot_crane = np.linalg.solve(M[np.ix_(iv_c, iv_c)], -M[np.ix_(iv_c, iv_t)] @ a_t - h[iv_c])
        fixed.SetPositions(fc, q)
        fixed.SetVelocities(fc, v)
        tau_a = base_acceleration_generalized_forces(fixed, fc, np.array([a_t[0], a_t[1], 0.0]))
        vdot_fixed = np.linalg.solve(
            fixed.CalcMassMatrix(fc), tau_a - fixed.CalcBiasTerm(fc) + fixed.CalcGravityGeneralizedForces(fc)
        )
        np.testing.assert_allclose(vdot_fixed, vdot_crane, rtol=0, atol=1e-9)
        assert np.abs(tau_a).max() > 0.1  # the term matters


def test_base_acceleration_term_is_gravity_of_the_opposite_field(plants):
    """Vertical a_W = (0, 0, -g) is free fall: tau_a cancels gravity's generalized forces."""
    _, _, fixed, fc = plants
    fixed.SetPositions(fc, [0.3, -0.4, 0.2, 0.5, 0.1])
    tau_a = base_acceleration_generalized_forces(fixed, fc, np.array([0.0, 0.0, -G]))
    np.testing.assert_allclose(tau_a, -fixed.CalcGravityGeneralizedForces(fc), rtol=0, atol=1e-12)


def test_base_acceleration_term_equals_a_hand_worked_planar_case(plants):
    """In the x-z plane (q1 = q3 = q4 = 0, absolute cable angles phi1 = q2, phi2 = q2 + q5, a
    point at depth l on a cable at (-l sin phi, 0, -l cos phi)), worked by hand from
    tau_a = -sum_i m_i (dp_i/dq)^T a with the cables' first moments about their tops
    S1 = (m_c1 / 2 + m_p + m_c2 + m_l) L1 and S2 = (m_c2 / 2 + m_l) L2:
    tau_q2 = S1 (a_x cos phi1 - a_z sin phi1) + S2 (a_x cos phi2 - a_z sin phi2),
    tau_q5 = S2 (a_x cos phi2 - a_z sin phi2), and zero on q1, q3, q4 (a has no y)."""
    _, _, fixed, fc = plants
    S1 = (M_C1 / 2 + M_P + M_C2 + M_L) * L1
    S2 = (M_C2 / 2 + M_L) * L2
    rng = np.random.default_rng(7)
    iq, iv = indices(fixed, SUSPENDED_JOINTS)
    for _ in range(5):
        phi1, phi2 = rng.uniform(-1.0, 1.0, 2)
        ax, az = rng.uniform(-3.0, 3.0, 2)
        q = np.zeros(5)
        q[iq[1]], q[iq[4]] = phi1, phi2 - phi1
        fixed.SetPositions(fc, q)
        tau = base_acceleration_generalized_forces(fixed, fc, [ax, 0.0, az])
        lever2 = ax * math.cos(phi2) - az * math.sin(phi2)
        expected = np.zeros(5)
        expected[iv[1]] = S1 * (ax * math.cos(phi1) - az * math.sin(phi1)) + S2 * lever2
        expected[iv[4]] = S2 * lever2
        np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12)


def test_plumb_equilibrium_equals_the_hand_worked_planar_case(plants):
    """A trolley accelerating at a along x: cable 2 hangs along g - a, phi2 = atan(a / g)
    (a cable at phi points along (-sin phi, 0, -cos phi)), and the load is below the trolley,
    L1 sin phi1 + L2 sin phi2 = 0, so q2 = phi1 = -asin(L2 sin phi2 / L1), q5 = phi2 - phi1.
    Along y (q1, q4 about x: a cable at psi points along (0, sin psi, -cos psi)):
    psi2 = -atan(a / g), q1 = psi1 = -asin(L2 sin psi2 / L1), q4 = psi2 - psi1. Any
    horizontal a: the load's offset is zero and q4, q5 carry no torque in the field g - a."""
    _, _, fixed, fc = plants
    iq, iv = indices(fixed, SUSPENDED_JOINTS)
    for a in (0.1, 1.0, -2.5):
        phi2 = math.atan(a / G)
        phi1 = -math.asin(L2 * math.sin(phi2) / L1)
        q = plumb_equilibrium(fixed, fc, [a, 0.0, 0.0])
        expected = np.zeros(5)
        expected[iq[1]], expected[iq[4]] = phi1, phi2 - phi1
        np.testing.assert_allclose(q, expected, rtol=0, atol=1e-10)
        psi2 = -math.atan(a / G)
        psi1 = -math.asin(L2 * math.sin(psi2) / L1)
        q = plumb_equilibrium(fixed, fc, [0.0, a, 0.0])
        expected = np.zeros(5)
        expected[iq[0]], expected[iq[3]] = psi1, psi2 - psi1
        np.testing.assert_allclose(q, expected, rtol=0, atol=1e-10)
    a_W = np.array([0.6, -0.8, 0.0])
    q = plumb_equilibrium(fixed, fc, a_W, q3=-1.0)
    fixed.SetPositions(fc, q)
    tau = fixed.CalcGravityGeneralizedForces(fc) + base_acceleration_generalized_forces(fixed, fc, a_W)
    assert np.max(np.abs(tau[[iv[3], iv[4]]])) < 1e-9
    assert np.max(np.abs(chain_load_swing(q[None, :]))) < 1e-10
    with pytest.raises(ValueError, match="horizontal"):
        plumb_equilibrium(fixed, fc, [0.0, 0.0, 1.0])


def test_plumb_set_point_is_an_equilibrium_of_the_feed_forward_law_and_q0_is_not(plants):
    """The fixed model with the inertial force tau_a of a constant trolley acceleration applied
    (the crane's dynamics, docs/crane.md section 7), PFL-C told the acceleration, at rest: on
    the plumb set point (reference = state = plumb_equilibrium) every joint's acceleration is
    zero, so the load can be held plumb; at q = 0 with reference 0 the joints accelerate, so
    it cannot (q = 0 is no equilibrium in the tilted field g - a)."""
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_pfl.systems.pfl_controller import PflController, PflControllerParams
    from drake_pfl.systems.platform_actuation import MakePlatformActuation

    a_W = np.array([0.8, 0.3, 0.0])
    _, _, fixed, fc = plants

    def accelerations(q):
        builder = DiagramBuilder()
        plant = builder.AddSystem(make_plant(FIXED))
        actuation = builder.AddSystem(MakePlatformActuation(plant, FIXED))
        wrench, poses = actuation.GetInputPort("wrench"), actuation.GetInputPort("body_poses")
        controller = builder.AddSystem(
            PflController(FIXED.name, PflControllerParams(mode="pfl_c"), has_base_acceleration=True)
        )
        builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
        builder.Connect(controller.get_wrench_output_port(), wrench)
        builder.Connect(plant.get_body_poses_output_port(), poses)
        builder.Connect(actuation.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
        reference = builder.AddSystem(ConstantVectorSource(np.concatenate((q, np.zeros(5)))))
        builder.Connect(reference.get_output_port(), controller.get_reference_input_port())
        base = builder.AddSystem(ConstantVectorSource(a_W))
        builder.Connect(base.get_output_port(), controller.get_base_acceleration_input_port())
        fixed.SetPositions(fc, q)
        tau_a = builder.AddSystem(ConstantVectorSource(base_acceleration_generalized_forces(fixed, fc, a_W)))
        builder.Connect(tau_a.get_output_port(), plant.get_applied_generalized_force_input_port())
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        plant.SetPositionsAndVelocities(plant.GetMyContextFromRoot(context), np.concatenate((q, np.zeros(5))))
        return diagram.EvalTimeDerivatives(context).CopyToVector()[-5:]

    q_star = plumb_equilibrium(fixed, fc, a_W)
    assert np.max(np.abs(accelerations(q_star))) < 1e-9
    vdot0 = accelerations(np.zeros(5))
    assert np.max(np.abs(vdot0)) > 0.1  # q = 0 is no equilibrium under the acceleration


def test_base_acceleration_term_is_the_sum_over_bodies_and_converts_to_autodiff(plants):
    """-m J_com^T a = -sum_i m_i J_vi^T a (J_vi of each body's centre of mass), on float and
    AutoDiffXd plants."""
    from pydrake.autodiffutils import ExtractValue, InitializeAutoDiff
    from pydrake.multibody.tree import JacobianWrtVariable

    _, _, fixed, fc = plants
    q, a = np.array([0.3, -0.2, 0.1, 0.4, 0.2]), np.array([1.0, 2.0, -0.5])
    fixed.SetPositions(fc, q)
    W = fixed.world_frame()
    by_bodies = np.zeros(5)
    for index in fixed.GetBodyIndices(fixed.GetModelInstanceByName("suspended_platform")):
        body = fixed.get_body(index)
        J = (
            fixed.CalcJacobianTranslationalVelocity(
                fc, JacobianWrtVariable.kV, body.body_frame(), body.CalcCenterOfMassInBodyFrame(fc), W, W
            )
            if body.get_mass(fc) > 0
            else np.zeros((3, 5))
        )
        by_bodies -= body.get_mass(fc) * J.T @ a
    tau_a = base_acceleration_generalized_forces(fixed, fc, a)
    np.testing.assert_allclose(tau_a, by_bodies, rtol=0, atol=1e-12)
    ad = fixed.ToAutoDiffXd()
    ad_context = ad.CreateDefaultContext()
    ad.SetPositions(ad_context, InitializeAutoDiff(q).ravel())
    np.testing.assert_allclose(
        ExtractValue(base_acceleration_generalized_forces(ad, ad_context, a)).ravel(), tau_a, rtol=0, atol=1e-12
    )


# 3. Swing modes and shapers.


def planar_modes_hz():
    """Small swings in one vertical plane by hand (absolute angles th1 of cable 1 and the
    platform, th2 of cable 2): T = 1/2 th'^T M th', V = 1/2 th^T K th."""
    m_below = M_P + M_C2 + M_L
    M = np.array(
        [
            [M_C1 * L1**2 / 3 + I_XX + m_below * L1**2, (M_C2 * L2 / 2 + M_L * L2) * L1],
            [(M_C2 * L2 / 2 + M_L * L2) * L1, M_C2 * L2**2 / 3 + M_L * L2**2],
        ]
    )
    K = G * np.diag([M_C1 * L1 / 2 + m_below * L1, M_C2 * L2 / 2 + M_L * L2])
    return np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * np.pi)


def test_swing_modes_agree_with_a_hand_worked_linearization(plants):
    crane, cc, fixed, fc = plants
    expected = planar_modes_hz()
    assert 0.36 < expected[0] < 0.38 and 0.72 < expected[1] < 0.74
    for plant, context in ((crane, cc), (fixed, fc)):
        modes = swing_modes(plant, context)
        np.testing.assert_allclose([m.frequency_hz for m in modes], expected, rtol=1e-9)
        assert all(m.damping_ratio < 1e-9 for m in modes)  # no joint damping in the URDF
    # Parameters come from the context: a heavier load lowers the first mode.
    from drake_pfl.model import apply_plant_parameters

    heavy = crane.CreateDefaultContext()
    apply_plant_parameters(crane, heavy, PlantParameters(load_mass=28.0))
    assert swing_modes(crane, heavy)[0].frequency_hz < expected[0] - 0.01


def test_zv_and_zvd_shapers_have_the_closed_form_impulses_and_residuals():
    mode = SwingMode(frequency_hz=0.5, damping_ratio=0.1)
    K = math.exp(-0.1 * math.pi / math.sqrt(1 - 0.01))
    Td = 1 / (0.5 * math.sqrt(1 - 0.01))
    zv, zvd = zv_shaper(mode), zvd_shaper(mode)
    np.testing.assert_allclose(zv.amplitudes, [1 / (1 + K), K / (1 + K)], rtol=1e-14)
    np.testing.assert_allclose(zv.times, [0, Td / 2], rtol=1e-14)
    np.testing.assert_allclose(zvd.amplitudes, np.array([1, 2 * K, K**2]) / (1 + K) ** 2, rtol=1e-14)
    np.testing.assert_allclose(zvd.times, [0, Td / 2, Td], rtol=1e-14)
    assert zv.residual_vibration(mode) < 1e-12 and zvd.residual_vibration(mode) < 1e-12
    # Undamped: V_ZV = |cos(pi r / 2)|, V_ZVD = cos^2(pi r / 2) at r = w / w_design.
    undamped = SwingMode(frequency_hz=0.4, damping_ratio=0.0)
    for r in (0.8, 0.9, 1.1, 1.3, 2.0):
        off = SwingMode(frequency_hz=0.4 * r, damping_ratio=0.0)
        c = abs(math.cos(math.pi * r / 2))
        assert zv_shaper(undamped).residual_vibration(off) == pytest.approx(c, abs=1e-12)
        assert zvd_shaper(undamped).residual_vibration(off) == pytest.approx(c**2, abs=1e-12)


def test_two_mode_shapers_cancel_both_modes_and_one_mode_shapers_only_the_first(plants):
    crane, cc, _, _ = plants
    modes = swing_modes(crane, cc)
    for kind in ("zv_two_modes", "zvd_two_modes"):
        shaper = design_shaper(kind, modes)
        assert sum(shaper.amplitudes) == pytest.approx(1.0, abs=1e-14)
        assert max(shaper.residual_vibration(m) for m in modes) < 1e-9
    for kind in ("zv", "zvd"):
        shaper = design_shaper(kind, modes)
        assert shaper.residual_vibration(modes[0]) < 1e-12
        assert shaper.residual_vibration(modes[1]) > 0.9  # the second mode is about 2x the first
    # ZV for both modes: [1/2, 1/2] at [0, T1/2] convolved with [1/2, 1/2] at [0, T2/2].
    T1, T2 = 1 / modes[0].frequency_hz, 1 / modes[1].frequency_hz
    np.testing.assert_allclose(
        design_shaper("zv_two_modes", modes).times, sorted([0, T2 / 2, T1 / 2, (T1 + T2) / 2]), atol=1e-11
    )
    with pytest.raises(ValueError, match="allowed values"):
        design_shaper("posicast", modes)


# The trolley command.


def test_trapezoidal_command_by_hand():
    """5 m at 1 m/s, 1 m/s^2, from t = 1 s: accelerate 1 s, cruise 4 s, brake 1 s."""
    move = TrolleyMove(start=[1.0, -2.0], goal=[1.0, 3.0], start_time=1.0)
    cmd = MakeTrolleyCommand(move, CraneConfig(), duration=10.0)
    traj = cmd.trajectory
    assert cmd.end_time == pytest.approx(7.0, abs=1e-12)
    for t, y, v, a in (
        (0.5, -2, 0, 0),
        (1.5, -1.875, 0.5, 1),
        (2.0, -1.5, 1, 0),
        (4.0, 0.5, 1, 0),
        (6.5, 2.875, 0.5, -1),
        (7.0, 3, 0, 0),
        (9.0, 3, 0, 0),
    ):
        np.testing.assert_allclose(traj.value(t).ravel(), [1.0, y], atol=1e-12)
        np.testing.assert_allclose(traj.EvalDerivative(t, 1).ravel(), [0, v], atol=1e-12)
        if t not in (2.0, 7.0):  # acceleration jumps there
            np.testing.assert_allclose(traj.EvalDerivative(t, 2).ravel(), [0, a], atol=1e-10)
    assert traj.end_time() == pytest.approx(10.0)
    # Short leg: a triangle, 0.25 m in 2 sqrt(0.25) = 1 s, peak speed 0.5 m/s.
    short = MakeTrolleyCommand(TrolleyMove(goal=[0.25, 0.0]), CraneConfig())
    assert short.end_time == pytest.approx(1.0, abs=1e-12)
    assert short.trajectory.EvalDerivative(0.5, 1).ravel()[0] == pytest.approx(0.5, abs=1e-12)


def test_waypoints_stop_at_each_point_and_the_shaped_command_is_the_convolution():
    crane = CraneConfig(max_speed=0.5, max_acceleration=0.5)
    move = TrolleyMove(waypoints=[[2.0, 0.0], [2.0, 1.0]])
    plain = MakeTrolleyCommand(move, crane)
    # Leg 1: 2 m at 0.5 m/s, 0.5 m/s^2: 1 s + 3 s + 1 s; leg 2: 1 m: 1 s + 1 s + 1 s.
    assert plain.end_time == pytest.approx(8.0, abs=1e-12)
    np.testing.assert_allclose(plain.trajectory.value(5.0).ravel(), [2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(plain.trajectory.EvalDerivative(5.0, 1).ravel(), [0.0, 0.0], atol=1e-12)
    shaper = zvd_shaper(SwingMode(frequency_hz=0.37, damping_ratio=0.05))
    shaped = MakeTrolleyCommand(move, crane, shaper)
    assert shaped.end_time == pytest.approx(8.0 + shaper.duration, abs=1e-12)
    for t in np.linspace(0.0, shaped.end_time, 37):
        expected = sum(
            A * plain.trajectory.value(max(t - ti, 0.0)).ravel() for A, ti in zip(shaper.amplitudes, shaper.times)
        )
        np.testing.assert_allclose(shaped.trajectory.value(t).ravel(), expected, atol=1e-12)
        speed = np.linalg.norm(shaped.trajectory.EvalDerivative(t, 1).ravel())
        assert speed <= 0.5 + 1e-12  # positive impulses summing to 1 keep the limits


# The drive and the state selector.


def test_joint_state_selector_picks_joints_by_name(plants):
    crane, _, _, _ = plants
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", make_crane_plant_unfinalized())
    plant.Finalize()
    port = AddJointStateSelector(builder, plant, ("q4", "trolley_y", "q1"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    set_crane_state(plant, pc, [0.1, 0.2, 0.3, 0.4, 0.5], [1, 2, 3, 4, 5], [6.0, 7.0], [8.0, 9.0])
    np.testing.assert_array_equal(port.Eval(port.get_system().GetMyContextFromRoot(context)), [0.4, 7.0, 0.1, 4, 9, 1])


def make_crane_plant_unfinalized():
    from drake_pfl.systems.crane import add_crane_mechanism

    plant = MultibodyPlant(time_step=0.0)
    add_crane_mechanism(plant)
    return plant


def test_drive_tracks_the_command_within_its_force_limit():
    """A 2 m move in y of the passive plant: the trolley arrives (1 mm), the drive force stays
    within a tight limit (320 N against m a_max = 305.7 N)."""
    crane = CraneConfig(max_force=320.0)
    move = TrolleyMove(start=[0.5, -1.0], goal=[0.5, 1.0])
    run = simulate_passive_move(crane, move, InputShaping(kind="none"), window=2.0)
    trolley = run.x[:, indices(make_crane_plant(), TROLLEY_JOINTS)[0]]
    np.testing.assert_allclose(trolley[-1], [0.5, 1.0], atol=1e-3)
    assert np.abs(trolley - run.trolley_command[:, :2]).max() < 5e-3
    assert run.kpis.peak_drive_force <= 320.0 + 1e-9
    assert run.kpis.peak_drive_force > 300.0  # it accelerated the 305.7 kg at 1 m/s^2
    assert np.abs(run.swing[:, 0]).max() < 1e-9 < np.abs(run.swing[:, 1]).max()  # a y move swings in y


def test_drive_ports_and_acceleration_command():
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", make_crane_plant_unfinalized())
    plant.Finalize()
    ports = AddCraneDrive(builder, plant, CraneConfig(), TrolleyMove(goal=[5.0, 0.0]), InputShaping(), duration=8.0)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    context.SetTime(0.5)

    def ev(port):
        return port.Eval(port.get_system().GetMyContextFromRoot(context))

    np.testing.assert_allclose(ev(ports.trolley_command), [0.125, 0, 0.5, 0], atol=1e-12)
    np.testing.assert_allclose(ev(ports.trolley_acceleration_W), [1.0, 0, 0], atol=1e-10)
    assert ports.command.end_time == pytest.approx(6.0)


# Config rules.


def check_move(move, crane=None):
    move.check(Checker("test", "move"), crane or CraneConfig())


@pytest.mark.parametrize(
    "config, match",
    [
        (CraneConfig(max_speed=-1.0), "max_speed' must be a positive"),
        (CraneConfig(max_acceleration=0.0), "max_acceleration' must be a positive"),
        (CraneConfig(max_force=-5.0), "max_force' must be a positive"),
        (CraneConfig(rail_half_length_y=-1.0), "rail_half_length_y' must be a positive"),
        (CraneConfig(trolley_mass=0.0), "trolley_mass' must be a positive"),
        (CraneConfig(bandwidth_hz=float("nan")), "bandwidth_hz' must be a positive"),
    ],
)
def test_crane_config_rules(config, match):
    with pytest.raises(ConfigError, match=match):
        config.check(Checker("test", "crane"))


def test_force_limit_must_accelerate_the_travelling_mass():
    with pytest.raises(ConfigError, match=r"max_force' is 200 N; accelerating 305.71 kg .* needs more than 305.71 N"):
        CraneConfig(max_force=200.0).check(Checker("test", "crane"), travelling_mass=305.71)


@pytest.mark.parametrize(
    "move, match",
    [
        (TrolleyMove(goal=[12.0, 0.0]), r"move.goal' is \[12.0, 0.0\], beyond the rails"),
        (TrolleyMove(waypoints=[[1.0, 1.0], [0.0, -11.0]]), r"move.waypoints\[1\]' is .* beyond the rails"),
        (TrolleyMove(waypoints=[[1.0, 1.0, 0.0]]), r"move.waypoints\[0\]' has 3 entries; a point \[x, y\] needs 2"),
        (TrolleyMove(waypoints=[]), "move.waypoints' is empty"),
        (TrolleyMove(waypoints=[1.0, 2.0]), r"move.waypoints\[0\]' must be a point \[x, y\], got 1.0"),
        (TrolleyMove(goal=[1.0, 0.0], waypoints=[[1.0, 0.0]]), "needs exactly one of goal and waypoints"),
        (TrolleyMove(), "needs exactly one of goal and waypoints"),
        (TrolleyMove(start=[1.0], goal=[1.0, 0.0]), "move.start' has 1 entries"),
        (TrolleyMove(goal=[1.0, 0.0], max_speed=2.0), "move.max_speed' must be at most 1 m/s"),
        (TrolleyMove(goal=[1.0, 0.0], max_acceleration=-1.0), "move.max_acceleration' must be a positive"),
        (TrolleyMove(goal=[1.0, 0.0], start_time=-1.0), "move.start_time' must be zero or positive"),
    ],
)
def test_move_rules(move, match):
    with pytest.raises(ConfigError, match=match):
        check_move(move)


def test_shaping_rule_and_yaml_loading():
    with pytest.raises(ConfigError, match="shaping.kind' is 'zvdd'; allowed values: none, zv, zvd"):
        InputShaping(kind="zvdd").check(Checker("test", "shaping"))
    move = yaml_load_typed(schema=TrolleyMove, data="start: [0, 1]\nwaypoints: [[2, 1], [2, 3]]\nmax_speed: 0.5\n")
    check_move(move)
    np.testing.assert_array_equal(move.points(), [[0, 1], [2, 1], [2, 3]])
    assert yaml_load_typed(schema=InputShaping, data="kind: zvd_two_modes\n").kind == "zvd_two_modes"


def test_add_crane_drive_checks_its_configs():
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", make_crane_plant_unfinalized())
    plant.Finalize()
    with pytest.raises(
        ConfigError, match="crane: field 'rail_half_length_x' is 25 m, beyond the joint trolley_x's limits"
    ):
        AddCraneDrive(
            builder,
            plant,
            CraneConfig(rail_half_length_x=25.0),
            TrolleyMove(goal=[1.0, 0.0]),
            InputShaping(),
            duration=1.0,
        )
    with pytest.raises(ConfigError, match="max_force' is 5e\\+06 N, above the actuator trolley_x_drive's effort limit"):
        AddCraneDrive(
            builder, plant, CraneConfig(max_force=5e6), TrolleyMove(goal=[1.0, 0.0]), InputShaping(), duration=1.0
        )
    with pytest.raises(ConfigError, match="crane: field 'move.goal' is"):
        AddCraneDrive(builder, plant, CraneConfig(), TrolleyMove(goal=[11.0, 0.0]), InputShaping(), duration=1.0)


def test_one_shaper_cannot_serve_different_x_and_y_swings():
    """With I_xx != I_yy the x and y swings have different modes: four, and the drive refuses."""
    from drake_pfl.model import apply_plant_parameters

    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", make_crane_plant_unfinalized())
    plant.Finalize()
    context = plant.CreateDefaultContext()
    apply_plant_parameters(plant, context, PlantParameters(platform_inertia=[0.0646, 0.5, 0.5]))
    assert len(swing_modes(plant, context)) == 4
    with pytest.raises(ValueError, match="x and y swings have different modes"):
        AddCraneDrive(
            builder,
            plant,
            CraneConfig(),
            TrolleyMove(goal=[1.0, 0.0]),
            InputShaping(kind="zv"),
            duration=1.0,
            plant_context=context,
        )


# KPIs.


def test_move_kpis_by_hand():
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    # Swing of 5 cm decaying to 0 linearly until t = 6 s, stop at 2 s.
    amplitude = np.clip(0.05 * (6.0 - t) / 4.0, 0.0, None)
    swing = np.column_stack((amplitude * np.cos(2 * np.pi * t), amplitude * np.sin(2 * np.pi * t)))
    force = np.column_stack((np.full_like(t, 10.0), -50.0 * np.exp(-t)))
    k = move_kpis(t, swing, stop_time=2.0, drive_force=force, band=0.01)
    assert k.residual_swing_peak == pytest.approx(0.05, abs=1e-12)
    # |swing| = 0.05 (6 - t) / 4 on [2, 6], 0 after: enters 1 cm at t = 5.2 s.
    assert k.settling_time == pytest.approx(3.2, abs=0.011)
    expected_rms = math.sqrt((0.05 / 4) ** 2 * (4.0**3 / 3) / 8.0)  # mean of (0.0125 (6 - t))^2 over [2, 10]
    assert k.residual_swing_rms == pytest.approx(expected_rms, rel=5e-3)
    assert k.peak_drive_force == 50.0
    never = move_kpis(t, np.column_stack((np.full_like(t, 0.02), 0 * t)), stop_time=2.0)
    assert math.isnan(never.settling_time) and math.isnan(never.peak_drive_force)
    with pytest.raises(ValueError, match="before the residual window's end"):
        move_kpis(t, swing, stop_time=2.0, window=9.0)


def test_load_swing_is_the_load_offset_below_the_trolley(plants):
    crane, cc, _, _ = plants
    x = np.zeros((1, crane.num_multibody_states()))
    set_crane_state(crane, cc, [0.1, 0.0, 0.0, 0.0, 0.0], np.zeros(5), [3.0, 4.0], np.zeros(2))
    x[0] = crane.GetPositionsAndVelocities(cc)
    # q1 swings both cables about world x: the load moves to +y by (L1 + L2) sin(0.1).
    np.testing.assert_allclose(load_swing(crane, x)[0], [0.0, (L1 + L2) * math.sin(0.1)], atol=1e-12)


# The study: shaped against unshaped moves of the passive plant.


@pytest.mark.slow
def test_two_mode_shaping_removes_the_residual_swing_of_a_5_m_move():
    """5 m in 6 s (1 m/s, 1 m/s^2), no platform wrench. Measured (docs/crane.md): unshaped
    410 mm peak residual, ZV for the first mode 44 mm, ZV for both modes 0.08 mm."""
    crane, move = CraneConfig(), TrolleyMove(goal=[5.0, 0.0])
    runs = {
        kind: simulate_passive_move(crane, move, InputShaping(kind=kind), window=6.0)
        for kind in ("none", "zv", "zv_two_modes")
    }
    none, zv, both = (runs[k].kpis.residual_swing_peak for k in ("none", "zv", "zv_two_modes"))
    assert runs["none"].stop_time == pytest.approx(6.0)
    assert 0.1 < none  # an unshaped stop leaves a swing of decimetres
    assert both < none / 10  # the property of the two-mode shaper
    assert both < zv < none  # the first mode alone leaves the second
    print(
        f"residual swing peak: none {none * 1e3:.1f} mm, zv {zv * 1e3:.1f} mm ({zv / none:.3f} of none), "
        f"zv_two_modes {both * 1e3:.3f} mm"
    )


# 8. The transport study: shipped scenarios, bad fields, poles, Meshcat, play, the feed-forward.


def test_shipped_crane_scenarios_are_the_six_cases_ideal_and_on_the_thrusters():
    expected = {  # name: (actuation, shaping kind, shaping modes, feed_forward)
        "crane_passive": ("none", "none", "passive", True),
        "crane_shaped": ("none", "zv_two_modes", "passive", True),
        "crane_pfl_c_feed_forward": ("ideal", "none", "passive", True),
        "crane_pfl_c": ("ideal", "none", "passive", False),
        "crane_shaped_pfl_c": ("ideal", "zv_two_modes", "passive", True),
        "crane_closed_loop_shaped_pfl_c": ("ideal", "zv", "closed_loop", False),
        "crane_pfl_c_feed_forward_thrusters": ("thrusters", "none", "passive", True),
        "crane_pfl_c_thrusters": ("thrusters", "none", "passive", False),
        "crane_shaped_pfl_c_thrusters": ("thrusters", "zv_two_modes", "passive", True),
        "crane_closed_loop_shaped_pfl_c_thrusters": ("thrusters", "zv", "closed_loop", False),
    }
    assert sorted(CRANE_SCENARIOS) == sorted(expected)
    assert len(CRANE_CASES) == 6
    for name, (actuation, kind, modes, feed_forward) in expected.items():
        s = load_scenario(name)
        assert (s.actuation, s.shaping.kind, s.shaping.modes, s.crane.feed_forward) == (
            actuation,
            kind,
            modes,
            feed_forward,
        ), name
        assert s.crane.hold_plumb, name
        assert s.trolley_move.points().tolist() == [[0.0, 0.0], [5.0, 0.0]]
        # The 5 m move at 1 m/s, 1 m/s^2: 1 s + 4 s + 1 s unshaped; zv_two_modes adds half of
        # each swing period (docs/crane.md section 4: 2.676 s / 2 + 1.364 s / 2 = 2.02 s); the
        # closed-loop ZV half the damped period of PFL-C's mode (0.4774 Hz, zeta 0.198: 1.071 s).
        end = trolley_command(s).end_time
        extra = {"none": 0.0, "zv_two_modes": 2.676 / 2 + 1.364 / 2, "zv": 0.5 / (0.4774 * math.sqrt(1 - 0.198**2))}
        assert end == pytest.approx(6.0 + extra[kind], abs=3e-3), name


@pytest.mark.parametrize(
    "text, match",
    [
        ("crane: {max_speed: -1.0}\ntrolley_move: {goal: [5.0, 0.0]}\n", r"'crane\.max_speed' must be a positive"),
        ("crane: {max_force: -5.0}\ntrolley_move: {goal: [5.0, 0.0]}\n", r"'crane\.max_force' must be a positive"),
        (
            "crane: {rail_half_length_x: -2.0}\ntrolley_move: {goal: [1.0, 0.0]}\n",
            r"'crane\.rail_half_length_x' must be a positive",
        ),
        (
            "crane: {}\ntrolley_move: {goal: [15.0, 0.0]}\n",
            r"'trolley_move\.goal' is \[15\.0, 0\.0\], beyond the rails",
        ),
        ("trolley_move: {goal: [5.0, 0.0]}\n", r"'trolley_move' needs a crane"),
        (
            "crane: {}\ntrolley_move: {goal: [5.0, 0.0]}\nfeedback: estimated\n",
            r"'feedback' must be true_state with a crane",
        ),
        ("crane: {}\n", r"'trolley_move' is required with a crane"),
        (
            "crane: {}\ntrolley_move: {goal: [5.0, 0.0]}\nshaping: {kind: zv, modes: closed}\n",
            r"'shaping\.modes' is 'closed'; allowed values: passive, closed_loop",
        ),
        (
            "crane: {}\ntrolley_move: {goal: [5.0, 0.0]}\nshaping: {kind: zv, modes: closed_loop}\nactuation: none\n",
            r"'shaping\.modes' is closed_loop, which needs the platform on",
        ),
        (
            "crane: {}\ntrolley_move: {goal: [5.0, 0.0]}\nreference: {q: [0.0, 0.1, 0.0, 0.0, 0.0]}\n",
            r"'reference\.q' must be zero on q1, q2, q4, q5 with crane\.hold_plumb .* nonzero on q2",
        ),
        ("crane: {plumb_blend_time: 0.0}\ntrolley_move: {goal: [5.0, 0.0]}\n", r"'crane\.plumb_blend_time' must be"),
        (
            "crane: {}\ntrolley_move: {goal: [5.0, 0.0]}\nshaping: {kind: zv_two_modes, modes: closed_loop}\n",
            r"'shaping\.kind' is 'zv_two_modes'; allowed values with modes: closed_loop: none, zv, zvd",
        ),
    ],
)
def test_bad_crane_fields_give_one_line_naming_the_field(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match) as info:
        load_scenario(path)
    assert "\n" not in str(info.value)


def test_chain_load_swing_is_the_load_offset_by_hand():
    """q2 = a (cable 1 about y) and q5 = b (the load's cable, relative): the load sits at
    x = L1 sin a + L2 sin(a + b) in front of the suspension point (docs/conventions.md)."""
    a, b = 0.1, -0.25
    swing = chain_load_swing(np.array([[0.0, a, 0.0, 0.0, b], [0.0] * 5]))
    np.testing.assert_allclose(np.abs(swing[0]), [abs(L1 * math.sin(a) + L2 * math.sin(a + b)), 0.0], atol=1e-12)
    np.testing.assert_allclose(swing[1], [0.0, 0.0], atol=1e-15)


def _split_poles(crane, fixed):
    """The crane's poles nearest to each fixed-model pole (one each) and the rest."""
    rest = list(crane)
    matched = []
    for p in fixed:
        k = int(np.argmin(np.abs(np.asarray(rest) - p)))
        matched.append(rest.pop(k))
    return np.array(matched), np.array(rest)


def test_crane_poles_are_the_chains_and_the_drives_and_a_stiff_drive_gives_the_fixed_models():
    from drake_pfl.studies.analysis import linearize

    base = load_scenario("crane_pfl_c_feed_forward")
    fixed = linearize(dataclasses.replace(base, crane=None, trolley_move=None)).poles
    errors = {}
    for bandwidth in (2.0, 20.0):
        s = dataclasses.replace(base, crane=dataclasses.replace(base.crane, bandwidth_hz=bandwidth))
        poles = crane_poles(s)
        assert len(poles) == len(fixed) + 6  # x, y of the trolley (4) and the PD's integrators (2)
        chain, rest = _split_poles(poles, fixed)
        errors[bandwidth] = np.max(np.abs(chain - fixed) / np.abs(fixed))
        integrators = rest[np.abs(rest) < 1e-6]
        drive = rest[np.abs(rest) >= 1e-6]
        assert len(integrators) == 2 and len(drive) == 4
        # Per axis s^2 + 2 zeta w s + w^2 with w = 2 pi bandwidth, zeta = 1 (m: the travelling
        # mass) shifted by the swinging chain: sum and product of the four within 3 %.
        w = 2 * math.pi * bandwidth
        assert abs(-drive.real.sum() / (2 * 2 * w) - 1) < 0.03
        assert abs(np.prod(drive).real ** 0.5 / w**2 - 1) < 0.03
    assert errors[2.0] < 0.01  # the 2 Hz drive already leaves the chain's poles within 1 %
    assert errors[20.0] < errors[2.0] / 20  # and a stiffer drive brings them closer


def test_closed_loop_shaper_is_designed_from_the_closed_loops_oscillatory_poles():
    """shaping.modes: closed_loop designs the shaper for the oscillatory poles of the scenario's
    own closed loop (Drake's Linearize, `crane_poles`): for PFL-C one mode (x and y alike), about
    0.477 Hz with damping ratio 0.198. The ZV shaper for it leaves that mode no residual; the
    passive two-mode shaper leaves it more than 0.1 of its unshaped amplitude (0.18 measured)."""
    from drake_pfl.builder import CraneClosedLoopModes

    s = load_scenario("crane_closed_loop_shaped_pfl_c")
    poles = crane_poles(s)
    upper = poles[poles.imag > 1e-9]
    assert len(upper) == 2 and abs(upper[0] - upper[1]) < 1e-9  # x and y
    (mode,) = CraneClosedLoopModes(s)
    assert mode.frequency_hz == pytest.approx(abs(upper[0]) / (2 * math.pi), rel=1e-12)
    assert mode.damping_ratio == pytest.approx(-upper[0].real / abs(upper[0]), rel=1e-12)
    assert mode.frequency_hz == pytest.approx(0.4774, abs=1e-3) and mode.damping_ratio == pytest.approx(0.198, abs=1e-3)
    shaper = trolley_command(s).shaper
    assert shaper == zv_shaper(mode)
    assert shaper.residual_vibration(mode) < 1e-12
    passive = trolley_command(load_scenario("crane_shaped_pfl_c")).shaper
    assert passive.residual_vibration(mode) > 0.1
    assert oscillatory_modes(np.array([-1 + 2j, -1 - 2j, -1 + 2j, -3.0])) == [
        SwingMode(frequency_hz=math.sqrt(5) / (2 * math.pi), damping_ratio=1 / math.sqrt(5))
    ]


def test_closed_loop_modes_with_a_yaw_set_point():
    """Linearized at rest on the set point: a yaw set point q3 = 0.5 gives the same mode as
    q3 = 0 (the chain's dynamics do not depend on the yaw)."""
    from drake_pfl.builder import CraneClosedLoopModes
    from drake_pfl.scenario import JointState

    s = load_scenario("crane_closed_loop_shaped_pfl_c")
    (mode,) = CraneClosedLoopModes(s)
    yawed = dataclasses.replace(s, reference=JointState(q=[0.0, 0.0, 0.5, 0.0, 0.0]))
    (mode_yawed,) = CraneClosedLoopModes(yawed)
    assert mode_yawed.frequency_hz == pytest.approx(mode.frequency_hz, rel=1e-9)
    assert mode_yawed.damping_ratio == pytest.approx(mode.damping_ratio, rel=1e-9)


def test_closed_loop_modes_in_a_wind_are_those_of_still_air():
    """A windy crane scenario's closed-loop shaper is designed in still air (the drag is no part
    of the loop's modes and `Linearize` cannot differentiate it): its diagram builds and the mode
    is the calm one, for the exact drag and the sampled one."""
    from drake_pfl.builder import CraneClosedLoopModes
    from drake_pfl.systems.wind import WindConfig, WindWindow

    s = load_scenario("crane_closed_loop_shaped_pfl_c")
    (calm,) = CraneClosedLoopModes(s)
    for update in ("continuous", "sampled"):
        windy = dataclasses.replace(
            s, wind=WindConfig(windows=[WindWindow(start=0.0, end=5.0, velocity=[4.0, 0.0, 0.0])], drag_update=update)
        )
        (mode,) = CraneClosedLoopModes(windy)
        assert mode == calm
        assert trolley_command(windy).shaper == trolley_command(s).shaper


def test_a_shaper_for_the_closed_loop_leaves_pfl_c_a_smaller_residual_than_one_for_the_passive_chain():
    """PFL-C not told the acceleration, the 5 m move, residual over 2.5 s after the stop: the ZV
    shaper of the closed loop's mode leaves less than 0.35 of what the passive chain's two-mode
    ZV leaves, which leaves less than 0.35 of no shaping (measured 9.6, 45 and 223 mm;
    docs/crane.md section 8).

    Each run ends with its residual window: 2.5 s, more than one period of the closed loop's
    0.477 Hz mode (2.09 s), so the window holds the largest swing of every residual oscillation
    of that mode however its phase falls at the stop (it decays after; the peaks, measured over
    1, 1.5, 2.2, 3 s and to 13 s, are the same three numbers). A shaper that left more residual
    still shows it inside the first period after the stop."""
    from drake_pfl.builder import CraneClosedLoopModes

    base = load_scenario("crane_closed_loop_shaped_pfl_c")
    window = 2.5
    assert window > 1 / CraneClosedLoopModes(base)[0].frequency_hz
    residual = {}
    for kind, modes in (("zv", "closed_loop"), ("zv_two_modes", "passive"), ("none", "passive")):
        s = dataclasses.replace(base, shaping=InputShaping(kind=kind, modes=modes))
        s = dataclasses.replace(s, duration=trolley_command(s).end_time + window)
        move = crane_move(s, name=kind, window=window)
        assert move.outcome == "completed"
        residual[kind] = move.kpis.residual_swing_peak
    assert residual["zv"] < 0.35 * residual["zv_two_modes"]
    assert residual["zv_two_modes"] < 0.35 * residual["none"]


def test_meshcat_draws_the_runway_the_bridge_and_the_trolley():
    from pydrake.geometry import Meshcat, MeshcatParams

    from drake_pfl.builder import CreateScenarioContext, MakeSuspendedPlatformDiagram

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    s = load_scenario("crane_pfl_c_feed_forward")
    diagram = MakeSuspendedPlatformDiagram(s, meshcat)
    Simulator(diagram, CreateScenarioContext(diagram, s)).Initialize()
    for body in ("crane_runway", "crane_bridge", "trolley", "platform", "load"):
        assert meshcat.HasPath(f"/drake/visualizer/suspended_platform_crane/{body}"), body
    assert not meshcat.HasPath("/drake/visualizer/suspended_platform_crane/no_such_body")


@pytest.mark.slow  # about 30 s: the recording is written as a standalone page
def test_simulate_with_meshcat_writes_a_replayable_crane_move(tmp_path):
    from drake_pfl.apps.cli import main

    out = tmp_path / "mc"
    assert (
        main(["simulate", "crane_pfl_c_feed_forward", "--meshcat", "--no-wait", "--duration", "1", "--out", str(out)])
        == 0
    )
    html = (out / "meshcat.html").read_text()
    assert "<html" in html.lower() and "animation" in html.lower()


def test_play_moves_the_trolley_on_its_buttons(tmp_path):
    from pydrake.geometry import Meshcat, MeshcatParams

    from drake_pfl.apps.play import BUTTON_TROLLEY_BACK, BUTTON_TROLLEY_FORWARD, PlaySession

    path = tmp_path / "short_move.yaml"
    path.write_text("crane: {}\ntrolley_move: {goal: [0.2, 0.0]}\nduration: 5.0\n")
    scenario = load_scenario(path)
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    s = PlaySession(scenario, meshcat, realtime_rate=0.0)
    assert {BUTTON_TROLLEY_FORWARD, BUTTON_TROLLEY_BACK} <= set(meshcat.GetButtonNames())
    assert not s.move_trolley_forward()  # the scenario's own move is still under way (0.89 s)
    for _ in range(20):
        s.step()  # to t = 1 s: at rest at 0.2 m
    np.testing.assert_allclose(s.trolley_position(), [0.2, 0.0], atol=1e-3)
    assert s.move_trolley_forward()
    assert s.context.get_time() == pytest.approx(1.0)
    np.testing.assert_allclose(s.trolley_goal(), [5.2, 0.0])
    for _ in range(20):
        s.step()  # 1 s into the new move: 0.5 m at 1 m/s^2
    assert s.trolley_position()[0] == pytest.approx(0.7, abs=0.01)
    assert not s.move_trolley_back()  # still moving
    assert not s.move_trolley([12.0, 0.0])  # beyond the rails (checked before the motion)
    s.reset()
    assert s.context.get_time() == 0.0
    np.testing.assert_allclose(s.trolley_goal(), [0.2, 0.0])


@pytest.mark.slow  # two short runs, figures: 10 to 25 s
def test_comparison_study_gives_one_row_per_scenario_with_finite_kpis(tmp_path):
    names = []
    for name, actuation in (("short_passive", "none"), ("short_thrusters", "thrusters")):
        path = tmp_path / f"{name}.yaml"
        path.write_text(f"crane: {{}}\ntrolley_move: {{goal: [0.5, 0.0]}}\nactuation: {actuation}\nduration: 2.5\n")
        names.append(str(path))
    rows = crane_study(tmp_path / "out", names, progress=lambda _: None)
    # One row per scenario run, then the row of the crane loop's poles (crane_pfl_c_feed_forward).
    assert [r["scenario"] for r in rows] == ["short_passive", "short_thrusters", "crane_pfl_c_feed_forward"]
    assert (tmp_path / "out" / "crane_poles.json").is_file()
    poles, rows = rows[-1], rows[:-1]
    assert poles["section"] == "crane" and "poles" in poles["ours"]
    for r in rows:
        assert r["section"] == "crane" and r["match"] is None and r["paper"] == "no paper number (beyond the paper)"
        assert np.isfinite(r["ours_value"]) and r["ours_value"] > 0.01  # 1 s after the stop it still swings
    assert "peak thrust" in rows[1]["ours"] and "platform off" in rows[0]["ours"]
    for name in ("crane.md", "crane.csv", "crane.png", "crane_swing.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    lines = (tmp_path / "out" / "crane.csv").read_text().splitlines()
    # The 0.5 m triangle at 1 m/s^2 stops at 2 sqrt(0.5) = 1.414 s.
    assert len(lines) == 3 and lines[1].startswith("short_passive,short_passive,none,completed,1.414")
    energy = float(lines[2].split(",")[-1])
    assert math.isfinite(energy) and energy > 0


def test_a_run_records_the_plumb_set_point_it_tracked():
    """simulate() logs the moving set point of a plumb-holding crane run (the figures' dashed
    reference and the KPIs use it): during the first acceleration pulse q2_ref is the plumb
    equilibrium of 1 m/s^2 (-0.0507 rad), and the constant set point is logged only without."""
    from drake_pfl.studies.simulate import simulate

    s = dataclasses.replace(load_scenario("crane_pfl_c_feed_forward"), duration=0.6)
    assert not s.reference_is_constant
    r = simulate(scenario=s)
    k = np.searchsorted(r.t, 0.5)
    q2 = load_scenario("crane_pfl_c_feed_forward").mechanism.joints.index("q2")
    assert r.x_ref[k, q2] == pytest.approx(-0.05072739, abs=1e-6)
    assert load_scenario("crane_pfl_c").reference_is_constant
    assert load_scenario("crane_passive").reference_is_constant  # the platform off: nothing tracks it


def test_constant_acceleration_the_feed_forward_holds_the_load_plumb_and_without_it_the_load_lags():
    """A trolley at constant acceleration a (0.1 m/s^2, from -5 m towards 5 m: the first 10 s of
    the triangle), measured over [8.5, 9.5] s (before the plumb set point starts its ramp to the
    braking at 10 s - plumb_blend_time / 2). At rest in the trolley's frame the passive joints
    carry no torque only with the load's cable along g - a, so q2 + q5 = atan(a / g) whatever
    the controller (hand-worked). Told the acceleration (feed_forward, hold_plumb), PFL-C holds
    the load plumb below the trolley: its deviation is below 1 % of the 23 mm of a chain
    hanging straight along g - a (measured 0.03 mm; the tolerance of docs/crane.md section 7).
    Not told (feed_forward: false), PFL-C keeps q = 0 as its set point and settles to a
    compromise, 15.6 mm off plumb (between half and 0.8 of the straight chain's)."""
    from drake_pfl.studies.simulate import simulate

    a = 0.1
    base = load_scenario("crane_pfl_c_feed_forward")
    assert base.crane.feed_forward and base.crane.hold_plumb
    results = {}
    for feed_forward in (True, False):
        s = dataclasses.replace(
            base,
            duration=9.5,
            crane=dataclasses.replace(base.crane, feed_forward=feed_forward, max_acceleration=a),
            trolley_move=dataclasses.replace(base.trolley_move, start=[-5.0, 0.0], goal=[5.0, 0.0]),
        )
        r = simulate(scenario=s)
        assert r.completed
        q = r.q[r.t >= 8.5]
        results[feed_forward] = (np.mean(q[:, 1] + q[:, 4]), np.max(np.abs(chain_load_swing(q[::50]))))
    tilt = math.atan(a / G)
    straight = (L1 + L2) * math.sin(tilt)
    for feed_forward, (cable, _) in results.items():
        assert abs(cable / tilt - 1) < 0.01, feed_forward
    assert results[True][1] < 0.01 * straight
    assert 0.5 * straight < results[False][1] < 0.8 * straight
