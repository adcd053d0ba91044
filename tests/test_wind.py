"""Wind source, quadratic drag, and the paper's heavy-load wind study."""

import contextlib
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.cpp_param import List
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces, RevoluteJoint, SpatialInertia
from pydrake.systems.framework import LeafSystem

import drake_pfl.builder as builder_module
from drake_pfl.builder import CreateScenarioContext, MakeSuspendedPlatformDiagram
from drake_pfl.checks import Checker, ConfigError
from drake_pfl.model import LOAD_BODY, PLATFORM_BODY, get_mechanism, make_plant
from drake_pfl.scenario import load_scenario
from drake_pfl.studies.simulate import simulate
from drake_pfl.systems import chain_model
from drake_pfl.systems import wind as wind_module
from drake_pfl.systems.crane import make_crane_plant
from drake_pfl.systems.wind import (
    AIR_DENSITY,
    DRAG_UPDATES,
    AerodynamicDrag,
    MakeWindSource,
    Turbulence,
    WindConfig,
    WindWindow,
    compiled_drag_kernel,
    wind_at,
)

PLANTS = {
    "suspended_platform": lambda: make_plant(get_mechanism("suspended_platform")),
    "planar_double_pendulum": lambda: make_plant(get_mechanism("planar_double_pendulum")),
    "crane": make_crane_plant,
}


class SpatialForceDrag(LeafSystem):
    """The drag as it was before the generalized-force drag (kept here only, as the reference):
    the plant's body spatial velocities in, the drag on platform and load out as spatial forces
    at the body origins (world frame), for the plant's applied-spatial-force input."""

    def __init__(self, plant, config: WindConfig):
        super().__init__()
        self._bodies = [
            (plant.GetBodyByName(PLATFORM_BODY).index(), config.platform_drag_area),
            (plant.GetBodyByName(LOAD_BODY).index(), config.load_drag_area),
        ]
        self._half_rho = 0.5 * config.air_density
        self._velocities = self.DeclareAbstractInputPort("body_velocities", Value[List[SpatialVelocity]]([]))
        self._wind = self.DeclareVectorInputPort("wind_velocity_W", 3)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: Value[List[ExternallyAppliedSpatialForce]]([]), self._CalcForces
        )

    def get_body_velocities_input_port(self):
        return self._velocities

    def get_wind_input_port(self):
        return self._wind

    def forces(self, V, w):
        forces = []
        for index, drag_area in self._bodies:
            rel = w - V[int(index)].translational()
            f = ExternallyAppliedSpatialForce()
            f.body_index = index
            f.p_BoBq_B = np.zeros(3)
            f.F_Bq_W = SpatialForce(np.zeros(3), self._half_rho * drag_area * np.linalg.norm(rel) * rel)
            forces.append(f)
        return forces

    def _CalcForces(self, context, output):
        output.set_value(self.forces(self._velocities.Eval(context), self._wind.Eval(context)))


def spatial_force_generalized_forces(plant, context, forces) -> np.ndarray:
    """tau of spatial forces as the plant applies them (MultibodyForces, CalcGeneralizedForces)."""
    mbf = MultibodyForces(plant)
    for f in forces:
        plant.get_body(f.body_index).AddInForce(context, f.p_BoBq_B, f.F_Bq_W, plant.world_frame(), mbf)
    return plant.CalcGeneralizedForces(context, mbf)


def random_states(plant, count, seed=3):
    rng = np.random.default_rng(seed)
    n = plant.num_positions() + plant.num_velocities()
    return [rng.uniform(-1.5, 1.5, n) for _ in range(count)]


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_generalized_drag_equals_the_spatial_forces_at_random_states(name):
    plant = PLANTS[name]()
    config = WindConfig()
    drag, old = AerodynamicDrag(plant, config), SpatialForceDrag(plant, config)
    assert drag.uses_chain_kernel()
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(4)
    for x in random_states(plant, 8):
        w = rng.uniform(-8.0, 8.0, 3)
        plant.SetPositionsAndVelocities(context, x)
        V = plant.get_body_spatial_velocities_output_port().Eval(context)
        expected = spatial_force_generalized_forces(plant, context, old.forces(V, w))
        scale = np.abs(expected).max()
        assert scale > 0.1  # N m: a case with drag worth comparing
        for tau in (drag.forces.kernel_generalized_forces(x, w), drag.forces.plant_generalized_forces(x, w)):
            assert np.abs(tau - expected).max() <= 1e-12 * scale


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_the_chain_kernel_has_the_plants_body_origins_and_jacobians(name):
    plant = PLANTS[name]()
    drag = AerodynamicDrag(plant, WindConfig())
    assert drag.uses_chain_kernel()  # else body_kinematics is the plant's own
    context = plant.CreateDefaultContext()
    world = plant.world_frame()
    for x in random_states(plant, 6, seed=5):
        p, J = drag.forces.body_kinematics(x)
        plant.SetPositionsAndVelocities(context, x)
        for i, body in enumerate((plant.GetBodyByName(PLATFORM_BODY), plant.GetBodyByName(LOAD_BODY))):
            J_drake = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, body.body_frame(), np.zeros(3), world, world
            )
            assert np.abs(p[i] - plant.EvalBodyPoseInWorld(context, body).translation()).max() < 1e-12
            assert np.abs(J[i] - J_drake).max() < 1e-12


def test_a_state_that_is_not_finite_gives_a_drag_that_is_not_finite_on_the_plants_path():
    """The plant's path refuses a non-finite state with an abort (SystemExit), which no caller
    could catch as a divergence: the drag is NaN instead, which the plant reports as an error."""
    plant = PLANTS["suspended_platform"]()
    drag = AerodynamicDrag(plant, WindConfig())
    x = np.zeros(plant.num_positions() + plant.num_velocities())
    assert np.isfinite(drag.forces.plant_generalized_forces(x, np.array([3.0, 0.0, 0.0]))).all()
    x[6] = np.nan
    assert np.isnan(drag.forces.plant_generalized_forces(x, np.array([3.0, 0.0, 0.0]))).all()
    x[6] = 0.0
    assert np.isnan(drag.forces.plant_generalized_forces(x, np.array([np.inf, 0.0, 0.0]))).all()


def test_hanging_still_in_a_steady_wind_the_cables_feel_their_lengths_times_the_drag():
    # At q = 0, v = 0: F_B = c_B |w| w at the platform (depth L1 below the suspension point) and
    # the load (L1 + L2). q1 about x: v = x × p, column (0, L, 0); q2 about y: (-L, 0, 0); q3
    # about the vertical through both bodies: 0; q4, q5 the same about the platform, lever L2.
    plant = PLANTS["suspended_platform"]()
    config = WindConfig()
    drag = AerodynamicDrag(plant, config)
    context = plant.CreateDefaultContext()
    L1 = -plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(PLATFORM_BODY)).translation()[2]
    L12 = -plant.EvalBodyPoseInWorld(context, plant.GetBodyByName(LOAD_BODY)).translation()[2]
    assert L1 == pytest.approx(1.5) and L12 == pytest.approx(2.25)  # the URDF's cables
    w = np.array([4.0, -3.0, 0.0])  # |w| = 5
    F_p = 0.5 * AIR_DENSITY * config.platform_drag_area * 5.0 * w
    F_l = 0.5 * AIR_DENSITY * config.load_drag_area * 5.0 * w
    expected = [
        L1 * F_p[1] + L12 * F_l[1],
        -L1 * F_p[0] - L12 * F_l[0],
        0.0,
        (L12 - L1) * F_l[1],
        -(L12 - L1) * F_l[0],
    ]
    x = np.zeros(10)
    for tau in (drag.generalized_forces(x, w), drag.forces.kernel_generalized_forces(x, w)):
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
    # e.g. q1: 1.5 * (0.5 * 1.225 * 0.15 * 5 * -3) + 2.25 * (0.5 * 1.225 * 0.027 * 5 * -3) N m
    assert tau[0] == pytest.approx(-2.0671875 - 0.558140625, rel=1e-12)


def test_a_body_moving_with_the_wind_feels_no_drag():
    plant = PLANTS["suspended_platform"]()
    drag = AerodynamicDrag(plant, WindConfig())
    assert np.abs(drag.generalized_forces(np.zeros(10), np.zeros(3))).max() == 0.0
    # At q = 0 a swing rate q1dot moves the platform at L1 q1dot along +y and the load at
    # (L1 + L2) q1dot + L2 q4dot: with q4dot = -q1dot both move at L1 q1dot = w_y.
    L1, q1dot = 1.5, 2.0
    x = np.zeros(10)
    x[5], x[8] = q1dot, -q1dot
    w = np.array([0.0, L1 * q1dot, 0.0])
    for tau in (drag.generalized_forces(x, w), drag.forces.kernel_generalized_forces(x, w)):
        assert np.abs(tau).max() < 1e-12
    # and the same state in still air does feel it (the test can fail)
    assert np.abs(drag.generalized_forces(x, np.zeros(3))).max() > 1.0


def test_the_compiled_kernel_gives_the_python_kernels_floats():
    pytest.importorskip("numba")
    if compiled_drag_kernel() is None:
        pytest.skip("numba kernels are off (DRAKE_PFL_NO_NUMBA) or do not compile here")
    for name, make in PLANTS.items():
        plant = make()
        drag = AerodynamicDrag(plant, WindConfig())
        assert drag.use_compiled_kernel() and drag.evaluates_compiled()
        rng = np.random.default_rng(6)
        for x in random_states(plant, 6, seed=7):
            w = rng.uniform(-8.0, 8.0, 3)
            assert np.array_equal(drag.generalized_forces(x, w), drag.forces.kernel_generalized_forces(x, w)), name


def test_the_drag_takes_up_the_compiled_kernel_after_its_calls_through_the_output_port(monkeypatch):
    if compiled_drag_kernel() is None:
        pytest.skip("numba kernels are off (DRAKE_PFL_NO_NUMBA) or not installed")
    monkeypatch.setattr(chain_model, "_COMPILED", {})  # as in a process without a drag before
    plant = PLANTS["suspended_platform"]()
    drag = AerodynamicDrag(plant, WindConfig())
    context = drag.CreateDefaultContext()
    x = random_states(plant, 1)[0]
    drag.get_wind_input_port().FixValue(context, [5.0, 1.0, 0.0])
    drag.get_state_input_port().FixValue(context, x)
    first = drag.get_generalized_forces_output_port().Eval(context).copy()
    for _ in range(wind_module.COMPILE_AFTER_CALLS - 1):  # the first call counts
        assert not drag.evaluates_compiled()
        drag.get_state_input_port().FixValue(context, x)  # a new value: evaluated again
        tau = drag.get_generalized_forces_output_port().Eval(context)
    assert drag.evaluates_compiled()
    assert np.abs(tau - first).max() <= 1e-12 * np.abs(first).max()
    # a later drag of the process starts on the kernel the first one took up
    assert AerodynamicDrag(plant, WindConfig()).evaluates_compiled()


def test_without_numba_the_drag_stays_on_the_plants_jacobians(monkeypatch):
    monkeypatch.setenv("DRAKE_PFL_NO_NUMBA", "1")
    monkeypatch.setattr(chain_model, "_COMPILED", {})
    plant = PLANTS["suspended_platform"]()
    drag = AerodynamicDrag(plant, WindConfig())
    assert drag.uses_chain_kernel() and not drag.use_compiled_kernel() and not drag.evaluates_compiled()
    x, w = random_states(plant, 1)[0], np.array([3.0, 2.0, -1.0])
    assert np.array_equal(drag.generalized_forces(x, w), drag.forces.plant_generalized_forces(x, w))


def test_a_chain_that_does_not_verify_falls_back_to_the_plant(monkeypatch):
    kernel = wind_module.drag_kernel

    def off_by_a_nanometre(u, chain, drag, kinematics, tau):  # a chain read wrongly
        kernel(u, chain, drag, kinematics, tau)
        kinematics[:, :3] += 1e-9

    monkeypatch.setattr(wind_module, "drag_kernel", off_by_a_nanometre)
    plant = PLANTS["suspended_platform"]()
    drag = AerodynamicDrag(plant, WindConfig())
    assert not drag.uses_chain_kernel() and not drag.use_compiled_kernel()
    with pytest.raises(RuntimeError, match="no verified chain"):
        drag.forces.kernel_generalized_forces(np.zeros(10), np.zeros(3))
    monkeypatch.undo()
    reference = AerodynamicDrag(plant, WindConfig())
    assert reference.uses_chain_kernel()  # the kernel itself does verify
    for x in random_states(plant, 3):
        w = np.array([5.0, -2.0, 1.0])
        assert np.abs(drag.generalized_forces(x, w) - reference.forces.kernel_generalized_forces(x, w)).max() < 1e-12


def test_a_joint_the_kernel_does_not_know_falls_back_to_the_plant():
    # A free-floating platform (Drake's quaternion floating joint: nq = 7, nv = 6) and the load
    # on a revolute joint below it.
    plant = MultibodyPlant(time_step=0.0)
    inertia = SpatialInertia.SolidBoxWithMass(1.0, 0.2, 0.2, 0.2)
    platform = plant.AddRigidBody(PLATFORM_BODY, inertia)
    load = plant.AddRigidBody(LOAD_BODY, inertia)
    plant.AddJoint(RevoluteJoint("swing", platform.body_frame(), load.body_frame(), [1.0, 0.0, 0.0]))
    plant.Finalize()
    assert plant.num_positions() == 8 and plant.num_velocities() == 7
    config = WindConfig()
    drag, old = AerodynamicDrag(plant, config), SpatialForceDrag(plant, config)
    assert not drag.uses_chain_kernel()
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(8)
    for _ in range(3):
        q = rng.uniform(-1.0, 1.0, 8)
        q[:4] /= np.linalg.norm(q[:4])
        x = np.concatenate((q, rng.uniform(-2.0, 2.0, 7)))
        w = rng.uniform(-8.0, 8.0, 3)
        plant.SetPositionsAndVelocities(context, x)
        V = plant.get_body_spatial_velocities_output_port().Eval(context)
        expected = spatial_force_generalized_forces(plant, context, old.forces(V, w))
        assert np.abs(drag.generalized_forces(x, w) - expected).max() <= 1e-12 * np.abs(expected).max()


def windy_case_a(duration=4.0):
    s = load_scenario(Path(__file__).resolve().parent.parent / "diagrams" / "case_a.yaml")
    s.duration = duration
    s.wind = WindConfig(windows=[WindWindow(start=0.5, end=3.0, velocity=[6.0, 3.0, 0.0])])
    return s


@contextlib.contextmanager
def spatial_force_drag_in_the_builder():
    """Within it, the builder's diagrams have the drag as it was: SpatialForceDrag on the plant's
    body velocities, its forces summed with the actuation's into the plant's applied-spatial-force
    input (AddWind and SumSpatialForces replaced). Yields the list of the drags' output ports."""
    pending = []
    sum_spatial_forces = builder_module.SumSpatialForces

    def add_wind(builder, plant, scenario, *, gust=False):
        assert not gust
        source = builder.AddSystem(MakeWindSource(scenario.wind, scenario.duration))
        drag = builder.AddNamedSystem("aerodynamic_drag", SpatialForceDrag(plant, scenario.wind))
        builder.Connect(plant.get_body_spatial_velocities_output_port(), drag.get_body_velocities_input_port())
        builder.Connect(source.get_output_port(), drag.get_wind_input_port())
        pending.append(drag.get_output_port())
        return builder_module.WindBlock(source.get_output_port(), drag.get_output_port(), None)

    def sum_with_drag(builder, plant, forces):
        sum_spatial_forces(builder, plant, forces + pending[-1:])

    with pytest.MonkeyPatch.context() as m:
        m.setattr(builder_module, "AddWind", add_wind)
        m.setattr(builder_module, "SumSpatialForces", sum_with_drag)
        yield pending


def test_a_windy_run_equals_the_spatial_force_drags_to_integration_round_off():
    scenario = windy_case_a()
    new = simulate(scenario=scenario)
    with spatial_force_drag_in_the_builder() as drags:
        old = simulate(scenario=scenario)
    assert len(drags) == 1
    calm = simulate(scenario=dataclasses.replace(scenario, wind=WindConfig()))
    assert new.completed and old.completed
    np.testing.assert_array_equal(new.t, old.t)
    assert np.abs(new.q - old.q).max() <= 1e-9  # measured 1.7e-16 rad
    assert np.abs(new.u - old.u).max() <= 1e-6  # N, N m; measured 1.3e-12
    assert np.abs(new.q - calm.q).max() > 1e-3  # the wind does move the platform


def sampled(scenario):
    return dataclasses.replace(scenario, wind=dataclasses.replace(scenario.wind, drag_update="sampled"))


def test_drag_update_is_checked_by_name():
    with pytest.raises(ConfigError, match=r"field 'wind.drag_update' is 'held'; allowed values: continuous, sampled$"):
        WindConfig(drag_update="held").check(Checker("scenario").at("wind"))
    for value in DRAG_UPDATES:
        WindConfig(drag_update=value).check(Checker("scenario").at("wind"))


def test_the_sampled_drag_is_the_drag_at_the_last_controller_sample():
    from pydrake.systems.analysis import Simulator

    scenario = sampled(windy_case_a())
    diagram = MakeSuspendedPlatformDiagram(scenario)
    context = CreateScenarioContext(diagram, scenario)
    plant, drag = diagram.GetSubsystemByName("plant"), diagram.GetSubsystemByName("aerodynamic_drag")
    hold = diagram.GetSubsystemByName("drag_hold")
    assert hold.period() == 1.0 / scenario.controller.rate_hz
    simulator = Simulator(diagram, context)
    t_k = 1.0  # a sample inside the wind's window
    simulator.AdvanceTo(t_k)
    x_k = plant.get_state_output_port().Eval(plant.GetMyContextFromRoot(context)).copy()
    expected = drag.generalized_forces(x_k, scenario.wind.windows[0].velocity)
    simulator.AdvanceTo(t_k + 0.5 / scenario.controller.rate_hz)
    held = hold.get_output_port().Eval(hold.GetMyContextFromRoot(context))
    x = plant.get_state_output_port().Eval(plant.GetMyContextFromRoot(context))
    assert np.abs(held - expected).max() <= 1e-12 * np.abs(expected).max()
    # and it is not the drag at the present state (the test can fail)
    now = drag.generalized_forces(x, scenario.wind.windows[0].velocity)
    assert np.abs(held - now).max() > 1e-9


def test_a_sampled_drag_run_stays_near_the_continuous_one():
    scenario = windy_case_a()
    continuous, held = simulate(scenario=scenario), simulate(scenario=sampled(scenario))
    assert continuous.completed and held.completed
    dq = np.abs(held.q - continuous.q).max()
    assert 1e-9 < dq < 1e-4  # rad


def test_wind_window_timing():
    config = WindConfig(windows=[WindWindow(start=1.0, end=2.5, velocity=[3.0, -1.0, 0.0])])
    source = MakeWindSource(config, duration=5.0)
    context = source.CreateDefaultContext()
    for t, expected in ((0.0, 0), (0.999, 0), (1.0, 1), (2.0, 1), (2.499, 1), (2.5, 0), (4.0, 0)):
        context.SetTime(t)
        np.testing.assert_allclose(source.get_output_port().Eval(context), expected * np.array([3.0, -1.0, 0.0]))
        np.testing.assert_allclose(wind_at(config, t)[0], expected * np.array([3.0, -1.0, 0.0]))


def turbulence(seed, config, t_final=120.0):
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    builder = DiagramBuilder()
    source = builder.AddSystem(MakeWindSource(config, t_final))
    log = LogVectorOutput(source.get_output_port(), builder, publish_period=0.01)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    Simulator(diagram, context).AdvanceTo(t_final)
    return log.FindLog(context).data().T


def test_turbulence_is_seeded_and_of_the_set_size():
    # L / V = 2 s: 120 s hold about 60 correlation times.
    config = WindConfig(turbulence=Turbulence(sigma=[1.0, 0.5, 0.0], length_scale=10.0, airspeed=5.0))
    a, b, c = turbulence(1, config), turbulence(1, config), turbulence(2, config)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.1
    std = np.concatenate((a, c)).std(axis=0)
    assert 0.7 < std[0] < 1.3 and 0.35 < std[1] < 0.65 and std[2] == 0.0


@pytest.fixture(scope="module")
def heavy_wind_run(diagrams_dir=None):
    s = load_scenario(Path(__file__).resolve().parent.parent / "diagrams" / "wind_heavy_load.yaml")
    return simulate(scenario=s)


@pytest.mark.slow  # a 30 s windy run (reproduce checks the same claims)
def test_heavy_load_wind_errors_have_the_papers_signs_and_vanish_after(heavy_wind_run):
    r = heavy_wind_run
    assert r.completed, r.reason
    during = (r.t > 17.0) & (r.t < 20.0)
    q = r.q[during].mean(axis=0)
    # paper: q1 +0.016, q2 -0.016, q4 +0.009, q5 -0.009 rad
    assert q[0] > 1e-4 and q[1] < -1e-4 and q[3] > 1e-4 and q[4] < -1e-4
    assert abs(q[0] + q[1]) < 0.1 * abs(q[0])  # symmetric wind, symmetric errors
    # the compensating force points against the wind: along -x and -y of the world
    u = r.u[during].mean(axis=0)
    f_W = np.array([-u[1], u[0]])  # at q ~ 0: x_C = +y_W, y_C = -x_W
    assert f_W[0] < 0 and f_W[1] < 0
    # and after the wind the errors return to (near) zero
    assert np.abs(r.q[-1]).max() < 0.05 * np.abs(q).max()
