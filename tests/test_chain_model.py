"""The estimator's compiled chain model (drake_pfl/systems/chain_model.py) against Drake: the model
diagram's f and h, Drake's dynamics for prismatic joints, damping and welded masses, the compiled
kernel against its Python run, and the estimator's use of it."""

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant, Propeller, PropellerInfo
from pydrake.multibody.tree import (
    BallRpyJoint,
    FixedOffsetFrame,
    JacobianWrtVariable,
    LinearSpringDamper,
    PrismaticJoint,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
    WeldJoint,
)
from pydrake.systems.framework import DiagramBuilder

from drake_pfl.builder import ESTIMATOR, MakeEstimatorChainModel, MakeEstimatorModel
from drake_pfl.scenario import load_scenario
from drake_pfl.studies.simulate import advance, build_run, collect
from drake_pfl.systems.chain_model import ChainModel, compiled_model_kernel
from drake_pfl.systems.sensors import ImuConfig, SensorNoise, SensorsConfig, add_imus
from drake_pfl.systems.state_estimator import StateEstimator

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


def diagram_f_h(model, x, u):
    context = model.CreateDefaultContext()
    model.GetInputPort("wrench").FixValue(context, u)
    context.SetContinuousState(x)
    return model.EvalTimeDerivatives(context).CopyToVector(), model.GetOutputPort("measurement").Eval(context)


def assert_relative(ours, theirs, tol):
    np.testing.assert_array_less(np.abs(ours - theirs) / (1.0 + np.abs(theirs)), tol)


# Mounted IMUs away from the body origins and turned, so that the sensor terms (w x r, alpha x r,
# R_BS) all count.
MOUNTED = SensorsConfig(
    platform_imu=ImuConfig(xyz=[0.1, -0.05, 0.03], rpy=[0.2, -0.1, 0.7], magnetometer=SensorNoise(white_std=0.6)),
    load_imu=ImuConfig(xyz=[0.0, 0.04, -0.02], rpy=[-0.3, 0.5, 0.1]),
)


@pytest.mark.parametrize("name", ["case_a_estimated", "planar_2dof", "crane_pfl_c"])
def test_chain_model_equals_the_model_diagram(name):
    scenario = dataclasses.replace(load_scenario(DIAGRAMS / f"{name}.yaml"), sensors=MOUNTED)
    if name == "planar_2dof":
        scenario = dataclasses.replace(scenario, sensors=SensorsConfig())
    model = MakeEstimatorModel(scenario)
    chain = MakeEstimatorChainModel(model, scenario)
    assert chain is not None
    nx, nu = model.CreateDefaultContext().num_continuous_states(), model.GetInputPort("wrench").size()
    rng = np.random.default_rng(1)
    for _ in range(4):
        x, u = rng.uniform(-1.5, 1.5, nx), rng.uniform(-500.0, 500.0, nu)
        f, h = diagram_f_h(model, x, u)
        assert_relative(chain.f(x, u), f, 1e-12)
        assert_relative(chain.h(x, u), h, 1e-12)


@pytest.mark.parametrize("sensors", [MOUNTED, SensorsConfig()], ids=["mounted", "default"])
@pytest.mark.parametrize("name", ["case_a_estimated", "crane_pfl_c"])
def test_finite_difference_jacobian_basis_equals_the_autodiff_one(name, sensors):
    """The chain model's basis of F = I + T A and H (five-point differences, compiled) against
    the estimator's AutoDiffXd one through the model diagram, block by block, relative to that
    block's largest entry over the rows (a block may be zero: with the default IMUs on the yaw
    axis, the torque's part of the readings)."""
    scenario = dataclasses.replace(load_scenario(DIAGRAMS / f"{name}.yaml"), sensors=sensors)
    model = MakeEstimatorModel(scenario)
    chain = MakeEstimatorChainModel(model, scenario)
    nx, nu = model.CreateDefaultContext().num_continuous_states(), model.GetInputPort("wrench").size()
    estimator = StateEstimator(model, scenario.sensors, scenario.estimator, period=1e-3, x0=np.zeros(nx))
    if not chain.use_compiled_kernel():
        pytest.skip("numba is not available")
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = rng.uniform(-1.0, 1.0, nx)
        ours, theirs = chain.jacobian_basis(x, nu, 1e-3), estimator._jacobian_basis(x)
        assert ours.shape == theirs.shape
        for block in (slice(0, nx * nx), slice(nx * nx, None)):
            scale = np.abs(theirs[:, block]).max()
            for row_ours, row_theirs in zip(ours, theirs):
                assert np.abs(row_ours[block] - row_theirs[block]).max() < 1e-9 * scale


def prismatic_damped_welded_chain():
    """A slider (prismatic) carrying a revolute arm on a turned, offset frame, and on the arm a
    telescope (prismatic: its Coriolis term needs a turning parent) to the load, a mass welded to
    the arm, every joint damped and the inertias full: the joint kinds and terms the suspended
    platform does not have, with a propeller on the arm. Returns the plant, its propellers and
    the damping per velocity."""
    plant = MultibodyPlant(time_step=0.0)
    world = plant.world_frame()

    def body(name, mass, p_BoBcm, I):
        return plant.AddRigidBody(name, SpatialInertia.MakeFromCentralInertia(mass, p_BoBcm, RotationalInertia(*I)))

    cart = body("cart", 2.0, [0.1, 0.0, 0.05], [0.03, 0.04, 0.05, 0.001, -0.002, 0.003])
    arm = body("arm", 0.5, [0.0, 0.0, -0.3], [0.004, 0.005, 0.002])
    load = body("load", 1.2, [0.01, -0.02, 0.0], [0.002, 0.003, 0.004])
    weight = body("weight", 0.8, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    hinge = plant.AddFrame(
        FixedOffsetFrame("hinge", cart.body_frame(), RigidTransform(RollPitchYaw(0.3, -0.2, 0.1), [0.05, 0.1, -0.02]))
    )
    rail = plant.AddFrame(
        FixedOffsetFrame("rail", arm.body_frame(), RigidTransform(RollPitchYaw(-0.2, 0.4, 0.0), [0.03, 0.0, -0.5]))
    )
    joints = [
        plant.AddJoint(PrismaticJoint("slider", world, cart.body_frame(), np.array([0.6, 0.8, 0.0]), damping=0.7)),
        plant.AddJoint(RevoluteJoint("hinge", hinge, arm.body_frame(), np.array([0.0, 0.6, 0.8]), damping=0.3)),
        plant.AddJoint(PrismaticJoint("telescope", rail, load.body_frame(), np.array([0.0, 0.0, 1.0]), damping=0.2)),
    ]
    plant.WeldFrames(arm.body_frame(), weight.body_frame(), RigidTransform([0.02, 0.0, -0.6]))
    plant.Finalize()
    damping = np.zeros(plant.num_velocities())
    for joint in joints:
        damping[joint.velocity_start()] = joint.default_damping()
    infos = [PropellerInfo(arm.index(), RigidTransform(RollPitchYaw(0.4, 0.2, 0.0), [0.0, 0.1, -0.2]), 1.0, 0.05)]
    return plant, infos, damping


class LoadImuOnly(SensorsConfig):
    """Only the load's IMU (the test chain has no platform body)."""

    def effective_imus(self):
        return {"load": self.load_imu}


def test_chain_model_equals_drake_for_prismatic_damped_and_welded_links():
    plant, infos, damping = prismatic_damped_welded_chain()
    X_BS = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.01, 0.02, -0.03])
    sensors = LoadImuOnly(load_imu=ImuConfig(xyz=list(X_BS.translation()), rpy=[0.1, 0.2, 0.3]))
    chain = ChainModel.from_plant(plant, infos, sensors)
    assert chain is not None
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    arm, tip = plant.get_body(infos[0].body_index), plant.GetBodyByName("load")
    assert np.all(damping > 0)
    g_W = plant.gravity_field().gravity_vector()
    rng = np.random.default_rng(2)
    for _ in range(4):
        x, u = rng.uniform(-1.0, 1.0, 6), rng.uniform(-20.0, 20.0, 1)
        plant.SetPositionsAndVelocities(context, x)
        # Drake's generalized forces: gravity, velocity terms, damping and the propeller's
        # force thrust_ratio u along +z_P at P and moment moment_ratio u about it.
        tau = plant.CalcGravityGeneralizedForces(context) - plant.CalcBiasTerm(context) - damping * x[3:]
        z_W = (arm.EvalPoseInWorld(context) @ infos[0].X_BP).rotation().col(2)
        Jv = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, arm.body_frame(), infos[0].X_BP.translation(), world, world
        )
        Jw = plant.CalcJacobianAngularVelocity(context, JacobianWrtVariable.kV, arm.body_frame(), world, world)
        tau += Jv.T @ (u[0] * z_W) + Jw.T @ (0.05 * u[0] * z_W)
        vdot = np.linalg.solve(plant.CalcMassMatrix(context), tau)
        assert_relative(chain.f(x, u), np.concatenate((x[3:], vdot)), 1e-12)
        # The accelerometer and gyroscope on the welded mass, from Drake's body accelerations.
        A_WB = plant.CalcSpatialAccelerationsFromVdot(context, vdot)[tip.index()]
        V_WB = tip.EvalSpatialVelocityInWorld(context)
        X_WS = tip.EvalPoseInWorld(context) @ X_BS
        r = X_WS.translation() - tip.EvalPoseInWorld(context).translation()
        w = V_WB.rotational()
        a_WS = A_WB.translational() + np.cross(A_WB.rotational(), r) + np.cross(w, np.cross(w, r))
        R_SW = X_WS.rotation().inverse()
        expected = np.concatenate((R_SW @ (a_WS - g_W), R_SW @ w))
        assert_relative(chain.h(x, u), expected, 1e-12)


def drake_chain_with_offset_frames(*, reverse_order=False, massless_middle=False):
    """A chain whose joints' frames on the child are not the body frames, a prismatic joint
    under a rotating parent, a weld with offset frames, damping everywhere, bodies added in
    either order (a massless middle one optionally), driven by Drake's `Propeller` (two, one
    with a negative moment ratio) and read by the project's IMUs (add_imus, turned and offset):
    one diagram with input `wrench` and output `measurement`, like the estimator's model."""
    plant = MultibodyPlant(time_step=0.0)

    def body(name, mass, p_BoBcm, I):
        if mass == 0.0:
            return plant.AddRigidBody(name, SpatialInertia.Zero())
        return plant.AddRigidBody(name, SpatialInertia.MakeFromCentralInertia(mass, p_BoBcm, RotationalInertia(*I)))

    inertias = {
        "cart": (2.0, [0.1, 0.0, 0.05], [0.03, 0.04, 0.05, 0.001, -0.002, 0.003]),
        "platform": (1.5, [0.02, -0.01, 0.03], [0.02, 0.03, 0.04, 0.001, 0.0, -0.001]),
        "middle": (0.0 if massless_middle else 0.3, [0.0, 0.0, -0.2], [0.001, 0.001, 0.0005]),
        "load": (1.2, [0.01, -0.02, 0.0], [0.002, 0.003, 0.004]),
    }
    names = list(inertias)[::-1] if reverse_order else list(inertias)
    bodies = {name: body(name, *inertias[name]) for name in names}

    def frame(name, on, rpy, p):
        return plant.AddFrame(FixedOffsetFrame(name, on.body_frame(), RigidTransform(RollPitchYaw(rpy), p)))

    world, b = plant.world_body(), bodies
    joints = [
        PrismaticJoint(
            "slider",
            frame("rail", world, [0.1, 0.2, 0.3], [0.5, 0.0, 1.0]),
            frame("cart_in", b["cart"], [0.3, -0.1, 0.2], [0.05, 0.02, -0.01]),
            [0.6, 0.8, 0.0],
            damping=0.7,
        ),
        RevoluteJoint(
            "hinge",
            frame("cart_out", b["cart"], [0.3, -0.2, 0.1], [0.05, 0.1, -0.02]),
            frame("platform_in", b["platform"], [-0.4, 0.1, 0.6], [0.03, -0.04, 0.07]),
            [0.0, 0.6, 0.8],
            damping=0.3,
        ),
        RevoluteJoint(
            "elbow",
            frame("platform_out", b["platform"], [0.0, 0.5, 0.0], [0.0, 0.0, -0.1]),
            frame("middle_in", b["middle"], [0.2, 0.0, -0.3], [0.0, 0.01, 0.02]),
            [1.0, 0.0, 0.0],
            damping=0.1,
        ),
        PrismaticJoint(
            "telescope",
            frame("middle_out", b["middle"], [-0.2, 0.4, 0.0], [0.03, 0.0, -0.5]),
            frame("load_in", b["load"], [0.1, 0.2, -0.3], [0.02, -0.03, 0.04]),
            [0.0, 0.0, 1.0],
            damping=0.2,
        ),
    ]
    for joint in joints:
        plant.AddJoint(joint)
    weight = body("weight", 0.8, [0.01, 0.02, 0.03], [0.001, 0.002, 0.003])
    plant.AddJoint(
        WeldJoint(
            "weld",
            frame("platform_weld", b["platform"], [0.1, 0.0, 0.2], [0.1, 0.0, 0.0]),
            frame("weight_in", weight, [0.0, 0.3, -0.1], [0.02, 0.0, 0.01]),
            RigidTransform(RollPitchYaw(0.2, 0.1, 0.0), [0.0, 0.05, -0.1]),
        )
    )
    plant.Finalize()
    propellers = [
        PropellerInfo(b["platform"].index(), RigidTransform(RollPitchYaw(0.4, 0.2, 0.0), [0.0, 0.1, -0.2]), 1.0, 0.3),
        PropellerInfo(b["load"].index(), RigidTransform(RollPitchYaw(-0.3, 0.0, 0.5), [0.02, 0.0, 0.1]), 0.7, -0.2),
    ]
    builder = DiagramBuilder()
    builder.AddSystem(plant)
    rotors = builder.AddSystem(Propeller(propellers))
    builder.Connect(plant.get_body_poses_output_port(), rotors.get_body_poses_input_port())
    builder.Connect(rotors.get_spatial_forces_output_port(), plant.get_applied_spatial_force_input_port())
    builder.ExportInput(rotors.get_command_input_port(), "wrench")
    measurement, _ = add_imus(builder, plant, MOUNTED, with_noise=False)
    builder.ExportOutput(measurement, "measurement")
    return plant, builder.Build(), propellers


@pytest.mark.parametrize("variant", [{}, {"reverse_order": True}, {"massless_middle": True}])
def test_chain_model_equals_drake_with_offset_joint_frames_propellers_and_imus(variant):
    plant, diagram, propellers = drake_chain_with_offset_frames(**variant)
    chain = ChainModel.from_plant(plant, propellers, MOUNTED)
    assert chain is not None
    rng = np.random.default_rng(5)
    for _ in range(4):
        x, u = rng.uniform(-1.5, 1.5, 8), rng.uniform(-20.0, 20.0, 2)
        f, h = diagram_f_h(diagram, x, u)
        assert_relative(chain.f(x, u), f, 1e-12)
        assert_relative(chain.h(x, u), h, 1e-12)


def test_compiled_kernel_equals_its_python_run_to_the_bit():
    scenario = dataclasses.replace(load_scenario(DIAGRAMS / "case_a_estimated.yaml"), sensors=MOUNTED)
    model = MakeEstimatorModel(scenario)
    python, compiled = MakeEstimatorChainModel(model, scenario), MakeEstimatorChainModel(model, scenario)
    if not compiled.use_compiled_kernel():
        pytest.skip("numba is not available")
    assert compiled.evaluates_compiled() and not python.evaluates_compiled()
    rng = np.random.default_rng(3)
    for _ in range(10):
        x, u = rng.uniform(-2.0, 2.0, 10), rng.uniform(-2000.0, 2000.0, 3)
        np.testing.assert_array_equal(compiled.f(x, u), python.f(x, u))
        np.testing.assert_array_equal(compiled.h(x, u), python.h(x, u))


def test_the_fused_prediction_equals_heuns_step_through_f_and_h_to_the_bit():
    """ChainModel.predict (one call) gives the floats of the estimator's Heun step written with f
    and numpy, and of h at its result, compiled and in Python; without a prediction x itself."""
    scenario = dataclasses.replace(load_scenario(DIAGRAMS / "case_a_estimated.yaml"), sensors=MOUNTED)
    model = MakeEstimatorModel(scenario)
    python, compiled = MakeEstimatorChainModel(model, scenario), MakeEstimatorChainModel(model, scenario)
    chains = [python] + ([compiled] if compiled.use_compiled_kernel() else [])
    rng = np.random.default_rng(4)
    T = 1e-3
    for _ in range(10):
        x, u = rng.uniform(-2.0, 2.0, 10), rng.uniform(-2000.0, 2000.0, 3)
        for chain in chains:
            k1 = chain.f(x, u)
            x_bar = x + (0.5 * T) * (k1 + chain.f(x + T * k1, u))
            ours, y = chain.predict(x, u, T)
            np.testing.assert_array_equal(ours, x_bar)
            np.testing.assert_array_equal(y, chain.h(x_bar, u))
            same, y0 = chain.predict(x, u, T, False)
            np.testing.assert_array_equal(same, x)
            np.testing.assert_array_equal(y0, chain.h(x, u))
    assert len(chains) == 2 or compiled_model_kernel() is None


def _basis_one_wrench_at_a_time(chain, x, nu, T):
    """The Jacobian basis as `_basis_kernel` defines it, each wrench's differences by whole
    `_model_kernel` evaluations (the kernel shares the u-free terms between wrenches)."""
    from drake_pfl.systems.chain_model import JACOBIAN_STEP, JACOBIAN_WRENCH, _model_kernel

    nx, ny = x.size, 3 * chain.sensors.shape[0]
    basis = np.empty((1 + nu, nx * nx + ny * nx))
    for i in range(1 + nu):
        u = np.zeros(nu)
        if i:
            u[i - 1] = JACOBIAN_WRENCH
        for j in range(nx):
            d = JACOBIAN_STEP * (1.0 + abs(x[j]))
            f, y = np.empty((4, nx)), np.empty((4, ny))
            for s, offset in enumerate((2.0, 1.0, -1.0, -2.0)):
                xs = x.copy()
                xs[j] = x[j] + offset * d
                _model_kernel(xs, u, chain.chain, chain.g_W, chain.forces, chain.sensors, f[s], y[s])
            w = 1.0 / (12.0 * d)
            for r in range(nx):
                basis[i, r * nx + j] = (-1.0 * f[0, r] + 8.0 * f[1, r] + -8.0 * f[2, r] + 1.0 * f[3, r]) * w
            for r in range(ny):
                basis[i, nx * nx + r * nx + j] = (-1.0 * y[0, r] + 8.0 * y[1, r] + -8.0 * y[2, r] + 1.0 * y[3, r]) * w
    basis[1:] = (basis[1:] - basis[0]) / JACOBIAN_WRENCH
    basis[:, : nx * nx] *= T
    basis[0, : nx * nx] += np.eye(nx).ravel()
    return basis


@pytest.mark.parametrize("name", ["case_a_estimated", "experiment_known_load_thrusters"])
def test_the_jacobian_basis_equals_one_wrench_at_a_time_to_the_bit(name):
    """Sharing the chain's terms and M's factor between the wrenches changes no float: the basis
    (compiled and in Python) equals the one built from whole model evaluations per wrench."""
    scenario = load_scenario(DIAGRAMS / f"{name}.yaml")
    model = MakeEstimatorModel(scenario)
    python, compiled = MakeEstimatorChainModel(model, scenario), MakeEstimatorChainModel(model, scenario)
    chains = [python] + ([compiled] if compiled.use_compiled_kernel() else [])
    nu = model.GetInputPort("wrench").size()
    x = np.random.default_rng(5).uniform(-1.0, 1.0, 10)
    expected = _basis_one_wrench_at_a_time(python, x, nu, 1e-3)
    for chain in chains:
        np.testing.assert_array_equal(chain.jacobian_basis(x, nu, 1e-3), expected)
    assert len(chains) == 2 or compiled_model_kernel() is None


def test_unsupported_plants_have_no_chain_model():
    plant = MultibodyPlant(time_step=0.0)
    body = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.AddJoint(BallRpyJoint("ball", plant.world_frame(), body.body_frame()))
    plant.Finalize()
    assert ChainModel.from_plant(plant, [], LoadImuOnly()) is None
    plant = MultibodyPlant(time_step=0.0)
    body = plant.AddRigidBody("bob", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.AddJoint(RevoluteJoint("pin", plant.world_frame(), body.body_frame(), np.array([1.0, 0.0, 0.0])))
    plant.AddForceElement(LinearSpringDamper(plant.world_body(), [0, 0, 0], body, [0, 0, 0], 1.0, 10.0, 0.1))
    plant.Finalize()
    assert ChainModel.from_plant(plant, [], LoadImuOnly()) is None
    for case in ("reflected rotor inertia", "gravity off"):
        plant = MultibodyPlant(time_step=0.0)
        instance = plant.AddModelInstance("arm")
        body = plant.AddRigidBody("bob", instance, SpatialInertia.SolidSphereWithMass(1.0, 0.1))
        joint = plant.AddJoint(RevoluteJoint("pin", plant.world_frame(), body.body_frame(), np.array([1.0, 0.0, 0.0])))
        if case == "gravity off":
            plant.mutable_gravity_field().set_enabled(instance, False)
        else:
            actuator = plant.AddJointActuator("motor", joint)
            actuator.set_default_rotor_inertia(0.5)
            actuator.set_default_gear_ratio(2.0)
        plant.Finalize()
        assert ChainModel.from_plant(plant) is None, case


def test_estimator_takes_the_chain_model_up_and_the_loop_is_unchanged(monkeypatch):
    """30 s of case_a_estimated would be the full check; 4 s cover both take-ups: at the first
    sample (a stretch that long, `take_up_kernels`) and mid-run after COMPILE_AFTER_SAMPLES
    samples (the countdown in the estimator's update, as in a run driven by its Simulator alone:
    here `take_up_kernels` made a no-op). Each against the same run on the model diagram, to
    rounding: the chain model differs from the model diagram in the last bits, which the
    filter's first samples (its initial covariance large) grow to about 1e-11 when both run
    compiled from the start; by 0.1 s the estimates agree to 1e-12 again."""
    import drake_pfl.builder as builder
    import drake_pfl.studies.simulate as simulate_module
    from drake_pfl.systems.chain_model import compiled_model_kernel

    if compiled_model_kernel() is None:
        pytest.skip("numba is not available")
    scenario = load_scenario(DIAGRAMS / "case_a_estimated.yaml")

    def run_of(chain_model: bool, countdown: bool):
        with monkeypatch.context() as m:
            if not chain_model:
                m.setattr(builder, "MakeEstimatorChainModel", lambda model, scenario: None)
            if countdown:
                m.setattr(simulate_module, "take_up_kernels", lambda run, t_final: [])
            run = build_run(scenario)
            estimator = run.station.GetSubsystemByName(ESTIMATOR)
            result = collect(run, advance(run, 4.0))
        assert estimator.model_evaluates_compiled() == chain_model and estimator.kernel_countdown() is None
        return result

    for countdown in (False, True):
        with_chain, without = run_of(True, countdown), run_of(False, countdown)
        assert with_chain.completed and without.completed
        early = with_chain.t < 0.1
        np.testing.assert_allclose(with_chain.q, without.q, rtol=0, atol=1e-12)
        e_with, e_without = with_chain.estimation.x_hat, without.estimation.x_hat
        # (after the countdown both ran their first 500 samples on numpy and the diagram alike)
        np.testing.assert_allclose(e_with[early], e_without[early], rtol=0, atol=1e-12 if countdown else 1e-10)
        np.testing.assert_allclose(e_with[~early], e_without[~early], rtol=0, atol=1e-12)


@pytest.mark.parametrize("corrupt", [1.01, math.nan])
def test_a_chain_model_that_disagrees_is_left_out_with_a_warning(corrupt):
    """Checked when taken up (the compiled kernel against the model diagram): a load 1 % off, or
    a NaN mass, leaves f, h and the Jacobians on the diagram."""
    from drake_pfl.systems.chain_model import compiled_model_kernel

    if compiled_model_kernel() is None:
        pytest.skip("numba is not available")
    scenario = load_scenario(DIAGRAMS / "case_a_estimated.yaml")
    model = MakeEstimatorModel(scenario)
    chain = MakeEstimatorChainModel(model, scenario)
    chain.chain = chain.chain.copy()
    chain.chain[-1, 32] *= corrupt  # the load's mass (column _MASS)
    estimator = StateEstimator(
        model, scenario.sensors, scenario.estimator, period=1e-3, x0=np.zeros(10), chain_model=chain
    )
    with pytest.warns(UserWarning, match="differs from the model diagram"):
        estimator.use_compiled_kernel()
    assert not estimator.model_evaluates_compiled()
    good = StateEstimator(
        model,
        scenario.sensors,
        scenario.estimator,
        period=1e-3,
        x0=np.zeros(10),
        chain_model=MakeEstimatorChainModel(model, scenario),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        good.use_compiled_kernel()
    assert good.model_evaluates_compiled()


def test_a_controller_chain_model_with_a_nan_mass_is_left_out(monkeypatch):
    from drake_pfl.systems import chain_model
    from drake_pfl.systems.pfl_controller import PflController, PflControllerParams

    if chain_model.compiled_mass_bias_kernel() is None:
        pytest.skip("numba is not available")
    original = ChainModel.from_plant

    def corrupted(plant, *args, **kwargs):
        model = original(plant, *args, **kwargs)
        model.chain = model.chain.copy()
        model.chain[-1, 32] = math.nan
        return model

    controller = PflController("suspended_platform", PflControllerParams())
    monkeypatch.setattr(ChainModel, "from_plant", staticmethod(corrupted))
    assert controller.use_compiled_kernel()
    assert not controller.evaluates_chain_model()
