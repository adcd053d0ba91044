"""Thrusters: config rules, allocation (exact, minimum thrust, limits, priority; closed form ==
QP; the lean float path == the matrix path), R_PC in closed form == the plant's, motor lag,
equivalence with the ideal actuation, power and energy of logged thrusts, AutoDiff."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant, Propeller
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JacobianWrtVariable,
    MultibodyForces,
    RevoluteJoint,
    SpatialInertia,
)
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

from drake_pfl.checks import Checker, ConfigError
from drake_pfl.model import PLATFORM_BODY, WrenchJacobian, add_mechanism, get_mechanism
from drake_pfl.studies.simulate import MAX_STEP_HAIR
from drake_pfl.systems import thrusters
from drake_pfl.systems.meshcat_overlay import MeshcatOverlay
from drake_pfl.systems.pfl_controller import PflController, PflControllerParams
from drake_pfl.systems.platform_actuation import MakePlatformActuation
from drake_pfl.systems.thrusters import (
    AddThrusterMotors,
    AddThrusters,
    MakeThrusters,
    ThrustAllocation,
    ThrustAllocator,
    ThrustersConfig,
    eight_thrusters,
    electrical_energy,
    electrical_power,
    find_yaw_map,
    four_thrusters,
    realized_wrench,
)

MECHANISM = get_mechanism("suspended_platform")
PRESETS = {"four": four_thrusters, "eight": eight_thrusters}
CASE_A = np.array([0.1, 0.2, 0.4, -0.1, -0.2])
HUGE = 1e5  # [N]: limits that never bind


def ev(port, context):
    """The value of a subsystem's output port in the root context."""
    return port.Eval(port.get_system().GetMyContextFromRoot(context))


def check(config):
    config.check(Checker("test", "thrusters"))


def lp_feasible(B, u, f_min, f_max) -> bool:
    """Independent feasibility test of B f = u, f_min <= f <= f_max."""
    prog = MathematicalProgram()
    f = prog.NewContinuousVariables(B.shape[1])
    prog.AddBoundingBoxConstraint(f_min, f_max, f)
    prog.AddLinearEqualityConstraint(B, u, f)
    return ClarabelSolver().Solve(prog).is_success()


def lp_min_total(B, u, f_min, f_max) -> float:
    prog = MathematicalProgram()
    f = prog.NewContinuousVariables(B.shape[1])
    prog.AddBoundingBoxConstraint(f_min, f_max, f)
    prog.AddLinearEqualityConstraint(B, u, f)
    prog.AddLinearCost(np.ones(B.shape[1]), f)
    result = ClarabelSolver().Solve(prog)
    assert result.is_success()
    return result.get_optimal_cost()


# Config.
def test_defaults_and_presets_pass_and_load_from_yaml():
    check(ThrustersConfig())
    check(eight_thrusters())
    loaded = yaml_load_typed(
        schema=ThrustersConfig,
        data="count: 8\narm_angles_deg: [45, 45, 135, 135, 225, 225, 315, 315]\n"
        "turn_signs: [1, -1, 1, -1, 1, -1, 1, -1]\nspin_directions: [1, 1, -1, -1, 1, 1, -1, -1]\n"
        "max_thrust: 20.0\n",
    )
    assert loaded == eight_thrusters(max_thrust=20.0)
    # No mutable default is shared between instances.
    a, b = ThrustersConfig(), ThrustersConfig()
    a.turn_signs[0] = -1
    assert b.turn_signs[0] == 1


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(turn_signs=[1, 1, 1, 1]), r"field 'thrusters.turn_signs' .*cannot make every small planar wrench"),
        (
            dict(arm_angles_deg=[45.0] * 4),
            r"field 'thrusters.arm_angles_deg' gives thrust directions and arms of rank 1 < 3",
        ),
        (dict(arm_angles_deg=[0.0, 90.0, 180.0]), r"'thrusters.arm_angles_deg' has 3 entries; count = 4 needs 4"),
        (dict(spin_directions=[1, 0, 1, -1]), r"'thrusters.spin_directions' entries must be \+1 or -1"),
        (dict(min_thrust=5.0, max_thrust=5.0), r"'thrusters.max_thrust' must exceed min_thrust = 5 N"),
        (dict(min_thrust=-1.0), r"'thrusters.min_thrust' must be zero or positive, got -1.0"),
        (dict(time_constant=-0.01), r"'thrusters.time_constant' must be zero or positive, got -0.01"),
        (dict(figure_of_merit=1.5), r"'thrusters.figure_of_merit' must be at most 1"),
        (dict(count=0), r"'thrusters.count' must be an integer at least 1"),
    ],
)
def test_bad_config_names_the_field(change, match):
    with pytest.raises(ConfigError, match=match):
        check(dataclasses.replace(ThrustersConfig(), **change))


def test_three_unidirectional_thrusters_are_refused():
    # Rank 3, but no positive thrusts cancel: with thrusts >= 0 some wrenches are unreachable.
    config = ThrustersConfig(
        count=3, arm_angles_deg=[0.0, 120.0, 240.0], turn_signs=[1, -1, 1], spin_directions=[1, -1, 1]
    )
    with pytest.raises(ConfigError, match=r"'thrusters.turn_signs' \[1, -1, 1\] with these arms cannot"):
        check(config)
    check(four_thrusters(min_thrust=20.0, max_thrust=21.0))  # a narrow range is fine


# Allocation.
def test_four_thruster_matrix_by_hand():
    r = ThrustersConfig().arm_radius
    s = math.sqrt(0.5)
    # Thruster 1 at 45 deg turned +90 deg: thrust along -e_t = (s, -s), tau_z = -r.
    B_hand = np.array([[s, -s, -s, s], [-s, -s, s, s], [-r, r, -r, r]])
    allocator = ThrustAllocator(four_thrusters())
    np.testing.assert_allclose(allocator.B, B_hand, atol=1e-15)
    assert allocator.has_closed_form
    # The null vector [1, 1, 1, 1]: equal thrusts cancel.
    np.testing.assert_allclose(allocator.B @ np.ones(4), 0.0, atol=1e-15)


@pytest.mark.parametrize("preset", PRESETS)
def test_feasible_wrenches_are_exact_with_minimum_total_thrust(preset):
    config = PRESETS[preset]()
    allocator = ThrustAllocator(config)
    rng = np.random.default_rng(1)
    for _ in range(40):
        u = allocator.B @ rng.uniform(config.min_thrust, config.max_thrust, config.count)
        f = allocator.solve(u)
        assert np.abs(allocator.B @ f - u).max() < 1e-6
        assert (f >= config.min_thrust).all() and (f <= config.max_thrust).all()
        total = lp_min_total(allocator.B, u, config.min_thrust, config.max_thrust)
        assert f.sum() <= total + 1e-4 * config.max_thrust


@pytest.mark.parametrize("preset", PRESETS)
def test_bounds_hold_for_random_and_extreme_wrenches(preset):
    config = PRESETS[preset](min_thrust=1.0)
    allocator = ThrustAllocator(config)
    rng = np.random.default_rng(2)
    extreme = [np.array(v) * 1e4 for v in ([1, 0, 0], [0, -1, 0], [0, 0, 1], [1, 1, -1], [-3, 2, 0.5])]
    for u in list(rng.normal(0.0, 80.0, (40, 3))) + extreme:
        f = allocator.solve(u)
        assert (f >= config.min_thrust).all() and (f <= config.max_thrust).all()


@pytest.mark.parametrize("preset", PRESETS)
def test_infeasible_priority_keeps_torque_and_force_direction(preset):
    config = PRESETS[preset]()
    allocator = ThrustAllocator(config)
    B, lo, hi = allocator.B, config.min_thrust, config.max_thrust
    rng = np.random.default_rng(3)
    for _ in range(10):
        F = rng.normal(0.0, 1.0, 2)
        F *= 150.0 / np.linalg.norm(F)  # beyond what four 28 N thrusters make
        tau = rng.uniform(-3.0, 3.0)
        u = np.array([F[0], F[1], tau])
        assert not lp_feasible(B, u, lo, hi)
        realized = B @ allocator.solve(u)
        assert abs(realized[2] - tau) < 1e-5  # tau_z kept
        # The force keeps its direction, scaled by s in [0, 1) ...
        s = realized[:2] @ F / (F @ F)
        assert 0.0 < s < 1.0
        assert np.linalg.norm(realized[:2] - s * F) < 1e-5
        # ... the largest: 0.1 % more is infeasible.
        assert not lp_feasible(B, np.array([*(1.001 * s * F), tau]), lo, hi)
    # tau_z alone infeasible: the largest feasible torque of its sign, no force.
    tau_max = config.count * hi * config.arm_radius / 2  # half the thrusters push each way
    realized = B @ allocator.solve(np.array([10.0, -5.0, 3.0 * tau_max]))
    np.testing.assert_allclose(realized, [0.0, 0.0, tau_max], atol=1e-4)


@pytest.mark.parametrize("min_thrust", [0.0, 0.5, 12.0])
def test_four_thruster_closed_form_equals_qp(min_thrust):
    config = four_thrusters(min_thrust=min_thrust)
    allocator = ThrustAllocator(config)
    rng = np.random.default_rng(4)
    feasible = [allocator.B @ rng.uniform(min_thrust, 28.0, 4) for _ in range(30)]
    infeasible = list(rng.normal(0.0, 100.0, (30, 3)))
    # Torque alone infeasible (at most 2 * 28 * 0.424 = 23.8 N m; less with min_thrust > 0).
    torque_bound = [np.array([rng.normal(0.0, 20.0), rng.normal(0.0, 20.0), t]) for t in (-40.0, 30.0, 100.0)]
    for u in feasible + infeasible + torque_bound:
        f = allocator.solve_closed_form(u)
        np.testing.assert_allclose(f, allocator.solve_qp(u), atol=2e-5 * config.max_thrust)
        # The lean float path allocates nothing but its result, and agrees with itself.
        assert allocator.closed_form_floats(*u.tolist()) == f.tolist()


def test_closed_form_by_hand():
    # Four thrusters, n = [1, 1, 1, 1], s = sqrt(1/2), r = 0.3 sqrt(2). Fx = 10 N: B^+ u =
    # (10 s / 2) [1, -1, -1, 1] = 3.5355 [1, -1, -1, 1]; alpha lifts the smallest to 0:
    # f = [7.0711, 0, 0, 7.0711].
    allocator = ThrustAllocator(four_thrusters())
    np.testing.assert_allclose(allocator.solve_closed_form([10.0, 0.0, 0.0]), [7.0711, 0, 0, 7.0711], atol=1e-4)
    # Fx = 100 N is infeasible: the largest force along x is 2 * 28 s = 39.598 N, with
    # thrusters 1 and 4 at 28 N.
    f = allocator.solve_closed_form([100.0, 0.0, 0.0])
    np.testing.assert_allclose(f, [28.0, 0.0, 0.0, 28.0], atol=1e-9)
    np.testing.assert_allclose(allocator.B @ f, [39.598, 0.0, 0.0], atol=1e-3)


def test_yaw_rotation_is_the_closed_form_in_q3():
    # R_PC = Rz(pi/2 - q3): C is cable 1 turned by +90 deg (URDF), P cable 1 turned by q3.
    allocation = ThrustAllocation(MECHANISM.name, ThrustersConfig())
    yaw = allocation.get_yaw_map()
    assert yaw.joint == "q3" and yaw.sign == -1.0 and abs(yaw.offset - np.pi / 2) < 1e-12
    rng = np.random.default_rng(5)
    for q in rng.uniform(-3.0, 3.0, (10, 5)):
        a = np.pi / 2 - q[2]
        Rz = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        np.testing.assert_allclose(allocation.CalcR_PC_from_plant(q), Rz, atol=1e-12)
        np.testing.assert_allclose(allocation.CalcR_PC(q), Rz, atol=1e-12)


def test_planar_mechanism_has_a_constant_closed_form_yaw():
    # Platform welded to cable 1, C turned +90 deg on cable 1: R_PC = Rz(pi/2) at every q.
    allocation = ThrustAllocation("planar_double_pendulum", ThrustersConfig())
    yaw = allocation.get_yaw_map()
    assert yaw.joint is None and yaw.position is None and abs(yaw.offset - np.pi / 2) < 1e-12
    for q in np.random.default_rng(6).uniform(-3.0, 3.0, (5, 2)):
        np.testing.assert_allclose(allocation.CalcR_PC(q), [[0.0, -1.0], [1.0, 0.0]], atol=1e-12)
        np.testing.assert_allclose(allocation.CalcR_PC_from_plant(q), [[0.0, -1.0], [1.0, 0.0]], atol=1e-12)
    # u = [Fx] along x_C = y_P: u_P = [0, Fx, 0]; and back.
    allocator = ThrustAllocator(ThrustersConfig())
    x = np.array([0.3, -0.2, 0.0, 0.0])
    f = allocation.CalcThrustCommand(np.array([12.0]), x)
    np.testing.assert_allclose(f, allocator.solve([0.0, 12.0, 0.0]), atol=1e-12)
    np.testing.assert_allclose(allocation.CalcRealizedWrench(f, x), [12.0], atol=1e-9)
    np.testing.assert_allclose(
        realized_wrench(ThrustersConfig(), "planar_double_pendulum", x[:2], f), [[12.0]], atol=1e-9
    )


def _two_joint_plant(*, swing_axis, platform_axis, wrench_frame_on="cable"):
    """world -revolute(swing_axis)- cable -revolute(platform_axis)- platform, with
    `wrench_frame` on `cable` (inboard of P) or on an extra body `other`."""
    plant = MultibodyPlant(time_step=0.0)
    inertia = SpatialInertia.SolidSphereWithMass(1.0, 0.1)
    cable = plant.AddRigidBody("cable", inertia)
    platform = plant.AddRigidBody(PLATFORM_BODY, inertia)
    plant.AddJoint(RevoluteJoint("swing", plant.world_frame(), cable.body_frame(), swing_axis))
    plant.AddJoint(RevoluteJoint("yaw", cable.body_frame(), platform.body_frame(), platform_axis))
    host = cable if wrench_frame_on == "cable" else plant.AddRigidBody("other", inertia)
    plant.AddFrame(FixedOffsetFrame("wrench_frame", host.body_frame(), RigidTransform()))
    plant.Finalize()
    return plant


def test_yaw_map_is_refused_unless_the_plant_confirms_it():
    x, z = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    # One revolute joint about z between C's body and P: found, R_PC = Rz(-q_yaw), verified.
    yaw = find_yaw_map(_two_joint_plant(swing_axis=x, platform_axis=z))
    assert yaw.joint == "yaw" and yaw.sign == -1.0 and abs(yaw.offset) < 1e-12
    # The joint between them about x instead of z: R_PC is no z rotation, the check refuses.
    assert find_yaw_map(_two_joint_plant(swing_axis=z, platform_axis=x)) is None
    # C not inboard of P: no closed form.
    assert find_yaw_map(_two_joint_plant(swing_axis=x, platform_axis=z, wrench_frame_on="other")) is None


@pytest.mark.parametrize("yaw_closed_form", [True, False])
@pytest.mark.parametrize("preset", PRESETS)
def test_lean_float_path_equals_the_matrix_path(preset, yaw_closed_form, monkeypatch):
    # The system's float path (closed-form R_PC, Python floats; or R_PC from the plant when
    # there is no closed form) against R_PC from the plant and the allocator's array interface.
    config = PRESETS[preset]()
    if not yaw_closed_form:
        monkeypatch.setattr(thrusters, "find_yaw_map", lambda plant: None)
    allocation = ThrustAllocation(MECHANISM.name, config)
    assert (allocation.get_yaw_map() is not None) == yaw_closed_form
    allocator = ThrustAllocator(config)
    rng = np.random.default_rng(7)
    rows = []
    for _ in range(20):
        x = np.concatenate((rng.uniform(-3.0, 3.0, 5), rng.normal(0.0, 1.0, 5)))
        u = rng.normal(0.0, [60.0, 60.0, 10.0])
        R_PC = allocation.CalcR_PC_from_plant(x[:5])
        u_P = np.concatenate((R_PC @ u[:2], u[2:]))
        f = allocation.CalcThrustCommand(u, x)
        np.testing.assert_allclose(f, allocator.solve(u_P), atol=1e-9)
        u_P_real = allocator.B @ f
        expected = np.concatenate((R_PC.T @ u_P_real[:2], u_P_real[2:]))
        np.testing.assert_allclose(allocation.CalcRealizedWrench(f, x), expected, atol=1e-9)
        rows.append((x[:5], f, expected))
    # The same for logged samples at once.
    q, f, expected = (np.array(column) for column in zip(*rows))
    np.testing.assert_allclose(realized_wrench(config, MECHANISM.name, q, f), expected, atol=1e-9)


@pytest.mark.parametrize("min_thrust", [0.0, 2.0])
def test_compiled_allocation_equals_the_python_float_path(min_thrust, monkeypatch):
    """The compiled closed form (numba) does the Python float path's operations in the same
    order: the same thrusts for feasible, force-infeasible and torque-infeasible wrenches at
    any yaw; without numba the Python path runs."""
    if thrusters.compiled_closed_form() is None:
        pytest.skip("numba not installed")
    config = four_thrusters(min_thrust=min_thrust)
    allocation = ThrustAllocation(MECHANISM.name, config)
    assert not allocation.evaluates_compiled()  # short runs stay in Python
    assert allocation.use_compiled_kernel() and allocation.evaluates_compiled()
    allocator = ThrustAllocator(config)
    rng = np.random.default_rng(8)
    wrenches = [allocator.B @ rng.uniform(min_thrust, config.max_thrust, 4) for _ in range(200)]
    wrenches += list(rng.normal(0.0, [100.0, 100.0, 10.0], (200, 3)))  # mostly infeasible
    wrenches += [np.array([rng.normal(0.0, 20.0), rng.normal(0.0, 20.0), t]) for t in (-40.0, 30.0, 100.0)]
    for u in wrenches:
        x = np.concatenate((rng.uniform(-4.0, 4.0, 5), rng.normal(0.0, 1.0, 5)))
        f = allocation.CalcThrustCommand(u, x)
        expected = allocation._thrust_command_python(u, x)
        assert np.abs(f - expected).max() <= 1e-13 * config.max_thrust
        assert f.min() >= config.min_thrust and f.max() <= config.max_thrust
    monkeypatch.setattr(thrusters, "_COMPILED", {})
    monkeypatch.setenv("DRAKE_PFL_NO_NUMBA", "1")
    assert not ThrustAllocation(MECHANISM.name, config).use_compiled_kernel()
    monkeypatch.undo()
    monkeypatch.setattr(thrusters, "COMPILE_AFTER_CALLS", 2)
    allocation = ThrustAllocation(MECHANISM.name, config)
    x = np.concatenate((rng.uniform(-4.0, 4.0, 5), rng.normal(0.0, 1.0, 5)))
    for k in range(4):
        assert allocation.evaluates_compiled() == (k >= 2)
        # `out`, on either path: the thrusts written into it, and it returned
        out = np.full(4, np.nan)
        assert allocation.CalcThrustCommand(wrenches[k], x, out=out) is out
        assert np.abs(out - allocation._thrust_command_python(wrenches[k], x)).max() <= 1e-13 * config.max_thrust
        if allocation.evaluates_compiled():  # the same floats as the kernel's new array
            np.testing.assert_array_equal(out, allocation.CalcThrustCommand(wrenches[k], x))
    for bad in (np.empty(3), np.empty(4, dtype=np.float32), np.empty(8)[::2], [0.0] * 4):
        with pytest.raises(ValueError, match="out must be a contiguous float64 array of shape"):
            allocation.CalcThrustCommand(wrenches[0], x, out=bad)
    with pytest.raises(ValueError, match="on the float path only"):
        allocation.ToAutoDiffXd().CalcThrustCommand(wrenches[0] * AutoDiffXd(1.0), x * AutoDiffXd(1.0), out=np.empty(4))


# Motors and the diagram.
def _open_loop(config, u, q, *, ideal=False):
    """Plant (at q) with the thrusters (or the ideal actuation) under the constant u."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, MECHANISM)
    plant.Finalize()
    source = builder.AddSystem(ConstantVectorSource(np.asarray(u, float)))
    if ideal:
        act = builder.AddSystem(MakePlatformActuation(plant, MECHANISM))
        builder.Connect(source.get_output_port(), act.GetInputPort("wrench"))
        builder.Connect(plant.get_body_poses_output_port(), act.GetInputPort("body_poses"))
        forces = act.GetOutputPort("spatial_forces")
        ports = None
    else:
        ports = AddThrusters(
            builder,
            plant,
            config,
            mechanism=MECHANISM,
            wrench=source.get_output_port(),
            state=plant.get_state_output_port(),
        )
        forces = ports.spatial_forces
    builder.Connect(forces, plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    return diagram, plant, context, forces, ports


def _generalized_forces(plant, plant_context, spatial_forces: list[ExternallyAppliedSpatialForce]):
    forces = MultibodyForces(plant)
    for F in spatial_forces:
        body = plant.get_body(F.body_index)
        R_WB = body.EvalPoseInWorld(plant_context).rotation()
        body.AddInForce(plant_context, R_WB @ F.p_BoBq_B, F.F_Bq_W, plant.world_frame(), forces)
    return plant.CalcGeneralizedForces(plant_context, forces)


@pytest.mark.parametrize("preset", PRESETS)
def test_zero_lag_huge_limits_equal_the_ideal_actuation(preset):
    config = PRESETS[preset](time_constant=0.0, max_thrust=HUGE, drag_torque_ratio=0.0)
    rng = np.random.default_rng(6)
    for _ in range(5):
        u = rng.normal(0.0, [500.0, 500.0, 20.0])
        q = rng.uniform(-1.0, 1.0, 5)
        diagram, plant, context, forces, ports = _open_loop(config, u, q)
        pc = plant.GetMyContextFromRoot(context)
        tau = _generalized_forces(plant, pc, ev(forces, context))
        ideal, iplant, icontext, iforces, _ = _open_loop(config, u, q, ideal=True)
        tau_ideal = _generalized_forces(iplant, iplant.GetMyContextFromRoot(icontext), ev(iforces, icontext))
        np.testing.assert_allclose(tau, tau_ideal, atol=1e-9 * np.abs(u).max())
        # Both equal J_u^T u (docs/conventions.md).
        np.testing.assert_allclose(tau, WrenchJacobian(plant, MECHANISM)(pc).T @ u, atol=1e-9 * np.abs(u).max())
        np.testing.assert_allclose(ev(ports.u_realized, context), u, atol=1e-9 * np.abs(u).max())


def test_rotor_reaction_torques_are_the_only_difference():
    k = 0.02
    config = four_thrusters(time_constant=0.0, max_thrust=HUGE, drag_torque_ratio=k)
    u, q = np.array([40.0, -25.0, 3.0]), np.array([0.2, -0.3, 0.7, 0.1, 0.4])
    diagram, plant, context, forces, ports = _open_loop(config, u, q)
    pc = plant.GetMyContextFromRoot(context)
    tau = _generalized_forces(plant, pc, ev(forces, context))
    f = ev(ports.thrust, context)
    # Reaction torque sum_i spin_i k f_i d_i, d_i rotated to the world by the platform pose.
    R_WP = plant.GetBodyByName(PLATFORM_BODY).EvalPoseInWorld(pc).rotation().matrix()
    a = np.radians(config.arm_angles_deg)
    turn = np.array(config.turn_signs)
    d_P = np.column_stack((turn * np.sin(a), -turn * np.cos(a), np.zeros(4)))
    M_W = R_WP @ (d_P.T @ (np.array(config.spin_directions) * k * f))
    J_w = plant.CalcJacobianSpatialVelocity(
        pc,
        JacobianWrtVariable.kV,
        plant.GetBodyByName(PLATFORM_BODY).body_frame(),
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )[:3]
    expected = WrenchJacobian(plant, MECHANISM)(pc).T @ u + J_w.T @ M_W
    np.testing.assert_allclose(tau, expected, atol=1e-9)
    assert np.abs(J_w.T @ M_W).max() > 1e-3  # the reaction torques are not negligible here


def test_motor_step_response_has_the_time_constant():
    tau_m = 0.095
    config = four_thrusters(time_constant=tau_m)
    u = np.array([20.0, 0.0, 0.0])
    diagram, plant, context, forces, ports = _open_loop(config, u, np.zeros(5))
    # The force has no torque about the yaw axis, so q3 and with it the command stay put.
    command = ev(ports.thrust_command, context).copy()
    simulator = Simulator(diagram, context)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(tau_m)
    np.testing.assert_allclose(ev(ports.thrust_command, context), command, atol=1e-9)
    assert command.max() > 5.0
    np.testing.assert_allclose(ev(ports.thrust, context), (1 - math.exp(-1)) * command, rtol=1e-5, atol=1e-6)
    simulator.AdvanceTo(3 * tau_m)
    np.testing.assert_allclose(ev(ports.thrust, context), (1 - math.exp(-3)) * command, rtol=1e-5, atol=1e-6)


def test_power_and_energy_by_hand():
    config = four_thrusters()
    # A = pi 0.381^2 / 4 = 0.11401 m^2, sqrt(2 * 1.225 * A) = 0.52851,
    # P = 10^1.5 / (0.6 * 0.52851) / 0.8 = 31.623 / 0.31711 / 0.8 = 124.65 W.
    np.testing.assert_allclose(electrical_power(config, [10.0, 10.0, 10.0, 10.0]), 124.65, rtol=1e-4)
    # Any leading shape; 0 N draws nothing; 40 N draws 8 times 10 N's power.
    P = electrical_power(config, np.array([[[0.0, 10.0, 40.0, 10.0]]] * 2))
    assert P.shape == (2, 1, 4)
    np.testing.assert_allclose(P[1, 0], [0.0, 124.65, 8 * 124.65, 124.65], rtol=1e-4)
    # Four thrusters at a constant 10 N for 2 s: 4 * 2 * 124.65 = 997.2 J, at any sampling.
    for K in (2, 3, 2001):
        t = np.linspace(0.0, 2.0, K)
        np.testing.assert_allclose(electrical_energy(config, t, np.full((K, 4), 10.0)), 997.2, rtol=1e-4)
    # Trapezoid between 4 x 10 N at t = 0 and 0 N at t = 1 s: (498.6 + 0) / 2 = 249.3 J.
    assert abs(electrical_energy(config, [0.0, 1.0], [[10.0] * 4, [0.0] * 4]) - 249.3) < 0.05
    assert electrical_energy(config, [0.0], [[10.0] * 4]) == 0.0


def test_power_refuses_the_wrong_thruster_count():
    with pytest.raises(ValueError, match=r"last axis must be count = 4"):
        electrical_power(four_thrusters(), np.zeros((5, 8)))
    with pytest.raises(ValueError, match=r"need \(K,\) and \(K, 4\)"):
        electrical_energy(four_thrusters(), np.zeros(3), np.zeros((5, 4)))
    with pytest.raises(ValueError, match=r"need \(K, n\) and \(K, 4\)"):
        realized_wrench(four_thrusters(), MECHANISM.name, np.zeros((5, 5)), np.zeros((5, 8)))


@pytest.mark.parametrize("time_constant, states", [(0.095, 4), (0.0, 0)])
def test_thrusters_block_has_only_the_motor_lag_state(time_constant, states):
    # No energy integrator (and so no eigenvalue at 0 in a linearized loop): the only
    # continuous states are the motor lags.
    diagram = MakeThrusters(_finalized_plant(), MECHANISM, four_thrusters(time_constant=time_constant))
    assert diagram.CreateDefaultContext().num_continuous_states() == states
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert outputs == {"spatial_forces", "thrust", "thrust_command", "u_realized"}


def test_autodiff_allocation_is_exact_to_first_order():
    config = four_thrusters(time_constant=0.0, max_thrust=HUGE)
    diagram = MakeThrusters(_finalized_plant(), MECHANISM, config)
    ad = diagram.ToAutoDiffXd()
    context = ad.CreateDefaultContext()
    u = np.array([30.0, -10.0, 2.0])
    ad.GetInputPort("wrench").FixValue(context, InitializeAutoDiff(u))
    x = np.concatenate((CASE_A, np.zeros(5)))
    ad.GetInputPort("state").FixValue(context, np.array([AutoDiffXd(v) for v in x]))
    realized = ad.GetOutputPort("u_realized").Eval(context)
    np.testing.assert_allclose(ExtractValue(realized).ravel(), u, atol=1e-9)
    np.testing.assert_allclose(ExtractGradient(realized), np.eye(3), atol=1e-9)
    # At zero wrench (all thrusters idle at 0 N) the derivative is still exact.
    ad.GetInputPort("wrench").FixValue(context, InitializeAutoDiff(np.zeros(3)))
    np.testing.assert_allclose(ExtractGradient(ad.GetOutputPort("u_realized").Eval(context)), np.eye(3), atol=1e-9)


def _finalized_plant():
    plant = MultibodyPlant(time_step=0.0)
    add_mechanism(plant, MECHANISM)
    plant.Finalize()
    return plant


# The closed loop.
def _closed_loop(config):
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, MECHANISM)
    plant.Finalize()
    controller = builder.AddNamedSystem("pfl_controller", PflController(MECHANISM.name, PflControllerParams()))
    reference = builder.AddSystem(ConstantVectorSource(np.zeros(10)))
    builder.Connect(reference.get_output_port(), controller.get_reference_input_port())
    builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
    zoh = builder.AddSystem(ZeroOrderHold(1e-3, 3))
    builder.Connect(controller.get_wrench_output_port(), zoh.get_input_port())
    if config is None:
        act = builder.AddSystem(MakePlatformActuation(plant, MECHANISM))
        builder.Connect(zoh.get_output_port(), act.GetInputPort("wrench"))
        builder.Connect(plant.get_body_poses_output_port(), act.GetInputPort("body_poses"))
        forces = act.GetOutputPort("spatial_forces")
    else:
        forces = AddThrusters(
            builder,
            plant,
            config,
            mechanism=MECHANISM,
            wrench=zoh.get_output_port(),
            state=plant.get_state_output_port(),
        ).spatial_forces
    builder.Connect(forces, plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), CASE_A)
    simulator = Simulator(diagram, context)
    simulator.get_mutable_integrator().set_target_accuracy(1e-9)
    simulator.AdvanceTo(1.0)
    return plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()


def test_closed_loop_with_ideal_thrusters_equals_the_ideal_loop():
    x_ideal = _closed_loop(None)
    x = _closed_loop(four_thrusters(time_constant=0.0, max_thrust=HUGE, drag_torque_ratio=0.0))
    assert np.abs(x_ideal[:5] - CASE_A).max() > 0.05  # the loop did move
    np.testing.assert_allclose(x, x_ideal, atol=1e-6)


def _sampled_thruster_loop(config, *, mixer: bool, t_final: float):
    """case A on `config`, the controller at 1 kHz: its own mixer and hold feeding
    AddThrusterMotors (as the builder wires it), or unheld feeding MakeThrusters(period=) (the
    block's own allocation system and ZeroOrderHold). Returns the states and the held thrust
    commands at the samples, and the loop's two allocations (for their compiled-kernel state)."""
    from pydrake.systems.primitives import LogVectorOutput

    period = 1e-3
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, MECHANISM)
    plant.Finalize()
    controller = builder.AddNamedSystem(
        "pfl_controller",
        PflController(
            MECHANISM.name, PflControllerParams(), period=period if mixer else None, thrusters=config if mixer else None
        ),
    )
    reference = builder.AddSystem(ConstantVectorSource(np.zeros(10)))
    builder.Connect(reference.get_output_port(), controller.get_reference_input_port())
    builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
    if mixer:
        motors = AddThrusterMotors(builder, plant, config)
        builder.Connect(plant.get_body_poses_output_port(), motors.body_poses)
        command = controller.get_thrust_command_output_port()
        builder.Connect(command, motors.thrust_command)
        allocation = controller.get_thrust_allocation()
        spatial_forces = motors.spatial_forces
    else:
        block = builder.AddSystem(MakeThrusters(plant, MECHANISM, config, period=period))
        builder.Connect(plant.get_body_poses_output_port(), block.GetInputPort("body_poses"))
        builder.Connect(controller.get_wrench_output_port(), block.GetInputPort("wrench"))
        builder.Connect(plant.get_state_output_port(), block.GetInputPort("state"))
        command = block.GetOutputPort("thrust_command")
        allocation = block.GetSubsystemByName("thrust_allocation")
        spatial_forces = block.GetOutputPort("spatial_forces")
    builder.Connect(spatial_forces, plant.get_applied_spatial_force_input_port())
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, publish_period=period)
    command_log = LogVectorOutput(command, builder, publish_period=period)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), CASE_A)
    simulator = Simulator(diagram, context)
    simulator.get_mutable_integrator().set_maximum_step_size(period * (1 + MAX_STEP_HAIR))
    simulator.AdvanceTo(t_final)
    return state_log.FindLog(context).data().T, command_log.FindLog(context).data().T, allocation


@pytest.mark.parametrize("preset", ["four", "eight"])
def test_the_controllers_mixer_gives_the_loop_of_the_blocks_own_allocation_and_hold(preset):
    """The sampled loop's allocation in the controller's update (`PflController(thrusters=)`,
    what the builder uses) against the thrusters block's own allocation system behind a
    ZeroOrderHold: the same trajectory and the same held commands to the bit, with the limits
    binding; four thrusters through the closed form's kernel take-up (COMPILE_AFTER_CALLS
    samples), eight through the QP."""
    from drake_pfl.systems.thrusters import COMPILE_AFTER_CALLS

    config = PRESETS[preset]()
    t_final = (COMPILE_AFTER_CALLS + 300 if preset == "four" else 300) * 1e-3
    x_mixer, f_mixer, mixer = _sampled_thruster_loop(config, mixer=True, t_final=t_final)
    x_block, f_block, block = _sampled_thruster_loop(config, mixer=False, t_final=t_final)
    assert mixer.evaluates_compiled() == block.evaluates_compiled()
    assert x_mixer.shape == x_block.shape and len(x_mixer) > round(t_final * 1e3)
    np.testing.assert_array_equal(x_mixer, x_block)
    np.testing.assert_array_equal(f_mixer, f_block)
    assert np.isclose(f_mixer, config.max_thrust).any()  # the infeasible branch ran
    assert np.abs(x_mixer[-1, :5] - CASE_A).max() > 0.05  # the loop moved


def test_the_mixer_needs_a_period():
    with pytest.raises(ValueError, match="thrusters .*need a period"):
        PflController(MECHANISM.name, PflControllerParams(), thrusters=four_thrusters())
    controller = PflController(MECHANISM.name, PflControllerParams(), period=1e-3)
    assert controller.get_thrust_command_output_port() is None and controller.get_thrust_allocation() is None


def test_a_controller_with_the_mixer_converts_to_autodiff_with_it():
    """The AutoDiffXd copy's update gives the float update's wrench and thrust commands, with
    the commands' derivatives in the state."""
    config = four_thrusters()
    controller = PflController(MECHANISM.name, PflControllerParams(), period=1e-3, thrusters=config)
    ad = controller.ToAutoDiffXd()
    assert ad.get_thrust_command_output_port().size() == config.count
    x = np.concatenate((CASE_A, np.full(5, 0.1)))
    updates = []
    for system, state in ((controller, x), (ad, InitializeAutoDiff(x))):
        context = system.CreateDefaultContext()
        assert context.num_discrete_state_groups() == 2
        system.get_state_input_port().FixValue(context, state)
        system.get_reference_input_port().FixValue(
            context, np.zeros(10) if system is controller else InitializeAutoDiff(np.zeros(10), 10)
        )
        updates.append(system.EvalUniquePeriodicDiscreteUpdate(context))
    for group in (0, 1):  # the wrench, the thrust commands
        value = updates[0].get_vector(group).value()
        ad_value = updates[1].get_vector(group).CopyToVector()
        np.testing.assert_allclose(ExtractValue(ad_value).ravel(), value, rtol=1e-12, atol=1e-9)
    f = updates[0].get_vector(1).value()
    assert np.isclose(f, config.max_thrust).any() and (f > 0).any()  # the limits bind: a real test
    gradient = ExtractGradient(updates[1].get_vector(1).CopyToVector())
    assert gradient.shape == (config.count, 10) and np.abs(gradient).max() > 1e-3


def test_with_an_estimator_and_thrusters_the_ekf_reads_the_controllers_held_wrench():
    """The EKF's update at t_k predicts under u_{k-1}: its wrench input is the controller's held
    wrench (its discrete state), between samples as at them."""
    from drake_pfl.builder import CONTROLLER, ESTIMATOR
    from drake_pfl.scenario import load_scenario
    from drake_pfl.studies.simulate import build_run

    s = load_scenario("case_a_thrusters")
    s.feedback = "estimated"
    run = build_run(s)
    run.simulator.Initialize()
    controller = run.station.GetSubsystemByName(CONTROLLER)
    estimator = run.station.GetSubsystemByName(ESTIMATOR)
    previous = None
    for t in (0.0105, 0.0205, 0.0305):
        run.simulator.AdvanceTo(t)
        held = controller.GetMyContextFromRoot(run.context).get_discrete_state(0).value()
        wrench_in = estimator.get_wrench_input_port().Eval(estimator.GetMyContextFromRoot(run.context))
        np.testing.assert_array_equal(wrench_in, held)
        assert np.abs(held).max() > 1.0 and (previous is None or np.abs(held - previous).max() > 1e-6)
        previous = held.copy()


@pytest.mark.parametrize("time_constant", [0.05, 0.0])
def test_the_thruster_motors_are_cpp_primitives_fed_at_the_lag_or_without_one_at_the_limits(time_constant):
    """AddThrusterMotors adds the motor lag (none at time constant 0), the limits and the rotors,
    C++ systems all, to the caller's builder; the commands go in at the first of them."""
    from pydrake.systems.primitives import FirstOrderLowPassFilter, Saturation

    config = dataclasses.replace(four_thrusters(), time_constant=time_constant)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, MECHANISM)
    plant.Finalize()
    motors = AddThrusterMotors(builder, plant, config)
    diagram = builder.Build()
    systems = {system.get_name(): system for system in diagram.GetSystems()}
    expected = {"plant", "thrust_limits", "propellers"} | ({"motor_lag"} if time_constant else set())
    assert set(systems) == expected
    assert isinstance(systems["thrust_limits"], Saturation)
    first = systems["motor_lag" if time_constant else "thrust_limits"]
    assert motors.thrust_command.get_system() is first
    if time_constant:
        assert isinstance(first, FirstOrderLowPassFilter)
    assert motors.thrust.get_system() is systems["thrust_limits"]
    assert isinstance(systems["propellers"], Propeller)
    assert motors.body_poses.get_system() is motors.spatial_forces.get_system() is systems["propellers"]
    assert motors.thrust_command.size() == motors.thrust.size() == config.count


def test_the_sampled_station_feeds_the_thrusters_from_the_controllers_mixer():
    from drake_pfl.builder import CONTROLLER, MakeSuspendedPlatformDiagram
    from drake_pfl.scenario import load_scenario

    scenario = load_scenario("case_a_thrusters")
    station = MakeSuspendedPlatformDiagram(scenario)
    controller = station.GetSubsystemByName(CONTROLLER)
    assert controller.get_thrust_allocation() is not None
    # The motors straight in the station, fed by the controller's held commands; no block.
    assert not station.HasSubsystemNamed(thrusters.THRUSTERS)
    lag, limits, rotors = (station.GetSubsystemByName(n) for n in ("motor_lag", "thrust_limits", "propellers"))
    plant = station.GetSubsystemByName("plant")
    edges = station.connection_map()  # {(system, input index): (system, output index)}
    command = controller.get_thrust_command_output_port()
    assert edges[(lag, lag.get_input_port().get_index())] == (controller, command.get_index())
    assert edges[(limits, limits.get_input_port().get_index())] == (lag, lag.get_output_port().get_index())
    forces = plant.get_applied_spatial_force_input_port()
    assert edges[(plant, forces.get_index())] == (rotors, rotors.get_spatial_forces_output_port().get_index())
    # The continuous loop (Linearize) keeps the block's own allocation.
    continuous = MakeSuspendedPlatformDiagram(scenario, loop="continuous")
    assert continuous.GetSubsystemByName(thrusters.THRUSTERS).HasInputPort("wrench")
    assert continuous.GetSubsystemByName(CONTROLLER).get_thrust_allocation() is None


@pytest.mark.parametrize(
    "name, feedback",
    [
        ("case_a_thrusters", "true_state"),
        ("case_a_thrusters", "estimated"),
        ("experiment_known_load_eight_thrusters", "true_state"),  # the QP through the builder
    ],
)
def test_logged_wrench_and_thrust_command_are_those_of_the_sample(name, feedback):
    """u[k] is the controller's wrench of sample k and thrust_command[k] its allocation at x[k]
    (both held by the controller and its mixer, logged a sample late and realigned), on true and
    on estimated state, with four and eight thrusters; the last sample included."""
    from drake_pfl.scenario import load_scenario
    from drake_pfl.studies.simulate import simulate

    s = load_scenario(name)
    s.feedback = feedback
    r = simulate(scenario=s, t_final=0.05)
    assert r.outcome == "completed" and len(r.t) == 51 == len(r.u) == len(r.thrusters.thrust_command)
    controller = PflController(s.model, s.controller)
    allocation = ThrustAllocation(s.model, s.thrusters)
    acted_on = r.estimation.x_hat if feedback == "estimated" else np.hstack((r.q, r.v))
    for k in (0, 1, 17, len(r.t) - 1):
        np.testing.assert_allclose(r.u[k], controller.CalcWrench(acted_on[k], r.x_ref[k]), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            r.thrusters.thrust_command[k], allocation.CalcThrustCommand(r.u[k], acted_on[k]), rtol=1e-12, atol=1e-9
        )
    assert np.abs(r.u[1] - r.u[0]).max() > 1e-3  # consecutive samples differ: a shift would show


@pytest.mark.parametrize("feedback", ["true_state", "estimated"])
def test_a_stopped_thruster_run_has_one_length_for_every_log(feedback):
    """A run that diverges early: t, u, thrust, thrust_command and u_realized all end at the same
    sample (held and unheld logs alike)."""
    from drake_pfl.scenario import load_scenario
    from drake_pfl.studies.simulate import simulate

    s = load_scenario("case_a_thrusters")
    s.feedback, s.divergence_velocity = feedback, 0.5
    r = simulate(scenario=s, t_final=1.0)
    assert r.outcome == "diverged" and 2 < len(r.t) < 1000, (r.outcome, len(r.t))
    rec = r.thrusters
    assert len(r.u) == len(rec.thrust) == len(rec.thrust_command) == len(rec.u_realized) == len(r.t)


def test_without_motor_lag_the_logged_thrust_is_the_samples_limited_command():
    """time_constant 0: the thrust is the held command, limited, logged a sample late and realigned;
    with limits that never bind the realized wrench is the commanded one (no one-sample shift)."""
    from drake_pfl.scenario import load_scenario
    from drake_pfl.studies.simulate import simulate

    s = load_scenario("case_a_thrusters")
    s.thrusters.time_constant, s.thrusters.max_thrust = 0.0, HUGE
    r = simulate(scenario=s, t_final=0.05)
    rec = r.thrusters
    np.testing.assert_allclose(rec.thrust, np.clip(rec.thrust_command, 0.0, HUGE), atol=1e-12)
    np.testing.assert_allclose(rec.u_realized, r.u, rtol=1e-9, atol=1e-9 * np.abs(r.u).max())
    assert np.abs(r.u[1:] - r.u[:-1]).max() > 1.0  # a shift by one sample would show


# Meshcat: the thrust arrows (and no wind arrow without wind).
class SpyMeshcat:
    """Records what the overlay sends: the objects set and each path's last transform and
    properties (duck-typed for Meshcat's SetObject, SetTransform and SetProperty)."""

    def __init__(self):
        self.objects, self.transforms, self.properties = set(), {}, {}

    def SetObject(self, path, shape, rgba=None):
        self.objects.add(path)

    def SetTransform(self, path, X, time_in_recording=0.0):
        self.transforms[path] = X

    def SetProperty(self, path, name, value, time_in_recording=0.0):
        self.properties[(path, name)] = value


def _overlay_loop(meshcat, config, thrust, q, *, with_wind=False):
    """Plant at q, the overlay fed the constant `thrust` (and zero wrench), advanced past its
    first publish; returns the overlay and the plant's context."""
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, MECHANISM)
    plant.Finalize()
    overlay = builder.AddSystem(
        MeshcatOverlay(plant, MECHANISM, meshcat, with_wind=with_wind, thrusters=config, thrust_scale=40.0)
    )
    builder.Connect(plant.get_body_poses_output_port(), overlay.get_body_poses_input_port())
    builder.Connect(
        builder.AddSystem(ConstantVectorSource(np.zeros(3))).get_output_port(), overlay.get_wrench_input_port()
    )
    if config is not None:
        builder.Connect(
            builder.AddSystem(ConstantVectorSource(np.asarray(thrust, float))).get_output_port(),
            overlay.get_thrust_input_port(),
        )
    if with_wind:
        builder.Connect(
            builder.AddSystem(ConstantVectorSource(np.array([3.0, 0.0, 0.0]))).get_output_port(),
            overlay.get_wind_input_port(),
        )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, q)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(0.0)  # the overlay's publish at t = 0 (offset 0)
    return overlay, plant, plant_context


def test_thrust_arrows_start_at_the_rotors_along_the_thrust_axes():
    config = four_thrusters()
    thrust = np.array([28.0, 10.0, 0.0, 4.0])
    q = np.array([0.2, -0.1, 0.7, 0.3, -0.2])
    spy = SpyMeshcat()
    overlay, plant, pc = _overlay_loop(spy, config, thrust, q)
    assert overlay.get_thrust_input_port().size() == 4
    assert overlay.wind_path + "/shaft" not in spy.objects  # no wind, no wind geometry
    X_WP = plant.GetBodyByName(PLATFORM_BODY).EvalPoseInWorld(pc)
    R_WP = X_WP.rotation().matrix()
    # Thruster i at a_i = 45 + 90 i deg: hub r [cos a_i, sin a_i, 0], axis -turn_i e_t,i (as
    # the columns of B_P in test_four_thruster_matrix_by_hand).
    r, s = config.arm_radius, math.sqrt(0.5)
    hubs_P = r * np.array([[s, s, 0], [-s, s, 0], [-s, -s, 0], [s, -s, 0]])
    axes_P = np.array([[s, -s, 0], [-s, -s, 0], [-s, s, 0], [s, s, 0]])
    for i, f in enumerate(thrust):
        path = overlay.thrust_path(i)
        assert f"{path}/shaft" in spy.objects and f"{path}/tip" in spy.objects
        visible = spy.properties[(path, "visible")]
        assert visible == (f > 0.0)
        if not visible:
            continue
        length = f / 40.0  # 1 m per 40 N
        p_W = X_WP @ hubs_P[i]
        d_W = R_WP @ axes_P[i]
        np.testing.assert_allclose(spy.transforms[f"{path}/tip"].translation(), p_W + length * d_W, atol=1e-12)
        np.testing.assert_allclose(spy.transforms[f"{path}/shaft"].translation(), p_W + 0.5 * length * d_W, atol=1e-12)
        np.testing.assert_allclose(spy.transforms[f"{path}/shaft"].rotation().col(2), d_W, atol=1e-12)
        np.testing.assert_allclose(spy.properties[(f"{path}/shaft", "scale")], [1.0, 1.0, length], rtol=1e-12)


def test_meshcat_paths_exist_only_for_what_is_configured():
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    meshcat.StartRecording()
    overlay, _, _ = _overlay_loop(meshcat, four_thrusters(), [5.0, 6.0, 7.0, 8.0], CASE_A)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    assert all(meshcat.HasPath(f"{overlay.thrust_path(i)}/shaft") for i in range(4))
    assert not meshcat.HasPath(overlay.wind_path)
    meshcat.Delete()
    overlay, _, _ = _overlay_loop(meshcat, None, None, CASE_A, with_wind=True)
    assert overlay.get_thrust_input_port() is None
    assert meshcat.HasPath(f"{overlay.wind_path}/shaft")
    assert not meshcat.HasPath(overlay.thrust_path(0))
