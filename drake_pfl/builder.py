"""The composition root: `MakeSuspendedPlatformDiagram(scenario, meshcat=None, *, loop=...)`, and
its body `AddSuspendedPlatform(builder, scenario, ...)`, which adds the same systems into a caller's
builder and returns the ports to export by name (`ExportStationPorts`; `simulate.build_run` adds
its loggers beside them).

Everything that simulates, analyses or shows the platform builds its diagram here, from the
`Add...` blocks below; each block adds one part of the diagram and returns a small typed bundle of
its ports. The sampled closed loop:

    reference ─► pfl_controller (u held at 1 kHz) ─► platform_actuation ─┐
                      ▲                                                 ├─► plant ─► state
                      └── state (true, or the estimator's) ◄────────────┘
    wind ─► aerodynamic_drag (on the plant's state) ─► plant's applied generalized forces
    plant ─► imus ─► state_estimator (feedback: estimated | observed)

A constant set point (`HeldReference`) is held by the controller itself, and its `reference`
output is the station's (no `reference` source: every system in the diagram costs each integrator
step a share of Drake's bookkeeping, about 1 % of the loop each); a moving one (a sinusoid, a
crane's plumb set point, play's slider offset) comes from the `reference` source into the
controller's `reference` input.

With the thrusters (actuation: thrusters) the sampled controller's update also allocates u to
the thrusters (the flight controller's mixer) and holds their commands:
    pfl_controller ─► thrust_command ─► motor_lag ─► thrust_limits ─► propellers ─► plant
(C++ primitives added straight into this diagram; the continuous loop keeps the `thrusters` block,
whose own thrust_allocation system allocates for `Linearize`).

Exported ports (by name; what a caller may use):
- outputs `state` (the true plant's (q, v)), `wrench` (u as commanded to the actuation: held in
  the sampled loop, so at t_k a logger still sees sample k-1's wrench; `simulate` realigns),
  with thrusters `thrust` and `thrust_command` (the sampled loop's: held like `wrench`; the
  continuous loop's also `u_realized`),
  `reference` (q_ref, v_ref; closed loops), `wind_velocity_W` (when the scenario has wind or the
  diagram is interactive), and with an estimator `estimated_state` (x̂_k|k, what the controller
  acts on), `estimate`, `estimator_covariance`, `skipped_samples` (the stored values of the last
  sample, for logging);
- inputs: `wrench` (loop="open"); with `interactive=True` (the play session)
  `reference_offset` (added to the scenario's reference), `controller_select` (see
  `ControllerSelection`), `push` (extra spatial forces) and `gust_W` (added to the scenario's
  wind).

To add a disturbance: write an `Add...` block that returns its `spatial_forces` output port and
append that port to `forces` in `AddSuspendedPlatform` (one line).
"""

import dataclasses

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.cpp_param import List
from pydrake.common.value import Value
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    ExternallyAppliedSpatialForce,
    ExternallyAppliedSpatialForceMultiplexer,
    MultibodyPlant,
)
from pydrake.systems.framework import Diagram, DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import Adder, ConstantVectorSource, PortSwitch, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from drake_pfl.model import add_mechanism, apply_plant_parameters, make_plant
from drake_pfl.scenario import Scenario
from drake_pfl.systems.chain_model import ChainModel
from drake_pfl.systems.crane import (
    AddCraneDrive,
    AddJointStateSelector,
    CranePorts,
    InputShaping,
    SwingMode,
    add_crane_mechanism,
    apply_crane_parameters,
    oscillatory_modes,
    plumb_reference,
)
from drake_pfl.systems.meshcat_overlay import MeshcatOverlay
from drake_pfl.systems.pfl_controller import CONTROLLER_MODES, PflController
from drake_pfl.systems.platform_actuation import MakePlatformActuation, propeller_infos
from drake_pfl.systems.sensors import Channel, add_imus
from drake_pfl.systems.state_estimator import StateEstimator
from drake_pfl.systems.thrusters import AddThrusterMotors, MakeThrusters
from drake_pfl.systems.wind import AerodynamicDrag, MakeWindSource, WindConfig

LOOPS = ("sampled", "continuous", "open")
THRUSTER_OUTPUTS = ("thrust", "thrust_command", "u_realized")

# Names of the subsystems (each system in the diagram is named).
PLANT = "plant"
CONTROLLER = "pfl_controller"
CONTROLLER_SWITCH = "controller_switch"
ESTIMATOR = "state_estimator"


@dataclasses.dataclass(frozen=True)
class PlantBlock:
    plant: MultibodyPlant
    scene_graph: object | None  # with a Meshcat only


@dataclasses.dataclass(frozen=True)
class ActuationBlock:
    wrench: InputPort | None  # u in the yaw-free cable frame C (None: the thrusters fed by a mixer)
    spatial_forces: OutputPort
    # Thrusters only: the state whose yaw the block's own allocation reads (None with a mixer),
    # the outputs to export (THRUSTER_OUTPUTS), and with a mixer the held thrust commands' input.
    state: InputPort | None = None
    outputs: dict = dataclasses.field(default_factory=dict)
    thrust_command: InputPort | None = None


@dataclasses.dataclass(frozen=True)
class WindBlock:
    wind_velocity_W: OutputPort
    generalized_forces: OutputPort  # the drag on platform and load, into the plant (AddWind)
    gust: InputPort | None  # extra wind added to the scenario's (with gust=True)


@dataclasses.dataclass(frozen=True)
class ControllerBlock:
    controller: PflController
    state: InputPort
    reference: InputPort | None  # None: the controller holds the scenario's constant set point
    wrench: OutputPort
    thrust_command: OutputPort | None = None  # with the thrusters' mixer (AddPflController mixer=)


@dataclasses.dataclass(frozen=True)
class ImuBlock:
    measurement: OutputPort
    channels: list[Channel]


@dataclasses.dataclass(frozen=True)
class EstimatorBlock:
    estimator: StateEstimator
    state: OutputPort  # x̂_k|k from the readings at t_k
    estimate: OutputPort
    covariance: OutputPort
    skipped_samples: OutputPort


@dataclasses.dataclass(frozen=True)
class StationPorts:
    """What `AddSuspendedPlatform` added: the name its diagram has when built alone, and the ports
    to export by name: `inputs` {name: the input ports that name feeds (one, or the two of the
    interactive controller selector)}, `outputs` {name: output port}."""

    name: str
    inputs: dict[str, list[InputPort]]
    outputs: dict[str, OutputPort]


def ExportStationPorts(builder: DiagramBuilder, station: StationPorts) -> None:
    """Exports `station`'s ports from `builder` under their names (a caller that feeds some inputs
    from systems of its own connects those and exports the rest itself)."""
    for name, ports in station.inputs.items():
        builder.ExportInput(ports[0], name)
        for port in ports[1:]:
            builder.ConnectInput(name, port)
    for name, port in station.outputs.items():
        builder.ExportOutput(port, name)


def AddPlant(builder: DiagramBuilder, scenario: Scenario, *, with_scene_graph: bool = False) -> PlantBlock:
    """The continuous-time plant of the scenario's mechanism (URDF, nominal parameters: the
    scenario's are written into the context by `CreateScenarioContext`)."""
    if with_scene_graph:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        plant.set_name(PLANT)
    else:
        plant, scene_graph = builder.AddNamedSystem(PLANT, MultibodyPlant(time_step=0.0)), None
    if scenario.crane is not None:
        add_crane_mechanism(plant)  # the same chain below a trolley (docs/crane.md)
    else:
        add_mechanism(plant, scenario.mechanism)
    plant.Finalize()
    return PlantBlock(plant, scene_graph)


def AddPlatformActuation(builder: DiagramBuilder, plant: MultibodyPlant, mechanism) -> ActuationBlock:
    """The ideal actuation: u applied exactly as forces and torque on the platform."""
    actuation = builder.AddSystem(MakePlatformActuation(plant, mechanism))
    builder.Connect(plant.get_body_poses_output_port(), actuation.GetInputPort("body_poses"))
    return ActuationBlock(actuation.GetInputPort("wrench"), actuation.GetOutputPort("spatial_forces"))


def AddThrusterActuation(
    builder: DiagramBuilder, plant: MultibodyPlant, scenario: Scenario, *, mixer: bool = False
) -> ActuationBlock:
    """The platform's thrusters (docs/thrusters.md): allocation of u at the yaw of `state`, motor
    lag, thrust limits, one Drake Propeller per rotor, as the `thrusters` block (MakeThrusters).
    With `mixer`, the allocation is the sampled controller's (AddPflController mixer=): only the
    motor lag, limits and rotors are added, straight into this diagram (AddThrusterMotors: C++
    systems), fed at `thrust_command` by the held commands; no `wrench` or `state` input and no
    `thrust_command` or `u_realized` output (`thrusters.realized_wrench` of the logs)."""
    if mixer:
        motors = AddThrusterMotors(builder, plant, scenario.thrusters)
        builder.Connect(plant.get_body_poses_output_port(), motors.body_poses)
        return ActuationBlock(None, motors.spatial_forces, None, {"thrust": motors.thrust}, motors.thrust_command)
    thrusters = builder.AddSystem(MakeThrusters(plant, scenario.mechanism, scenario.thrusters))
    builder.Connect(plant.get_body_poses_output_port(), thrusters.GetInputPort("body_poses"))
    return ActuationBlock(
        thrusters.GetInputPort("wrench"),
        thrusters.GetOutputPort("spatial_forces"),
        thrusters.GetInputPort("state"),
        {name: thrusters.GetOutputPort(name) for name in THRUSTER_OUTPUTS},
    )


def AddActuation(
    builder: DiagramBuilder, plant: MultibodyPlant, scenario: Scenario, *, mixer: bool = False
) -> ActuationBlock | None:
    """The scenario's actuation: ideal (u exactly), its thrusters (with `mixer`: fed by the
    sampled controller's mixer), or nothing (actuation: none)."""
    if scenario.actuation == "thrusters":
        return AddThrusterActuation(builder, plant, scenario, mixer=mixer)
    if scenario.actuation == "none":
        return None
    return AddPlatformActuation(builder, plant, scenario.mechanism)


def AddCrane(builder: DiagramBuilder, plant: MultibodyPlant, scenario: Scenario) -> CranePorts:
    """The crane's drive along the scenario's trolley move, shaped (shaping.kind) for the swing
    modes of the simulated plant, as the operator's shaper would be designed for the load it
    carries: the passive chain's (shaping.modes: passive) or the closed loop's with the
    scenario's controller (closed_loop: `CraneClosedLoopModes`)."""
    design = plant.CreateDefaultContext()
    apply_plant_parameters(plant, design, scenario.plant)
    apply_crane_parameters(plant, design, scenario.crane)
    modes = None
    if scenario.shaping.kind != "none" and scenario.shaping.modes == "closed_loop":
        modes = CraneClosedLoopModes(scenario)
    return AddCraneDrive(
        builder,
        plant,
        scenario.crane,
        scenario.trolley_move,
        scenario.shaping,
        duration=scenario.duration,
        plant_context=design,
        modes=modes,
    )


def CraneClosedLoopPoles(scenario: Scenario) -> np.ndarray:
    """The poles of the continuous closed loop of a crane scenario (Drake's `Linearize` of
    `MakeSuspendedPlatformDiagram(scenario, loop="continuous")`), unshaped, about the trolley at
    rest at its start and the chain at rest on the set point: the chain's, the drive's (two per axis,
    near -2 pi bandwidth_hz), the motors' with thrusters, and the drive PidController's two
    integrator states (at 0: ki = 0); sorted by real part. The move is delayed past t = 0, so
    the command (and the feed-forward) is at rest there; the air is still (a wind's drag is no
    part of the loop's modes, and `Linearize` cannot differentiate it)."""
    from pydrake.systems.framework import InputPortSelection, OutputPortSelection
    from pydrake.systems.primitives import Linearize

    if scenario.crane is None:
        raise ValueError("CraneClosedLoopPoles needs a scenario with a crane")
    move = scenario.trolley_move
    at_rest = dataclasses.replace(
        scenario,
        shaping=InputShaping(),
        wind=WindConfig(),
        trolley_move=dataclasses.replace(move, start_time=max(move.start_time, 1.0)),
        duration=max(scenario.duration, move.start_time + 1.0),
        # At rest on the set point (q3 may be nonzero; the plumb set point of no acceleration
        # is the set point itself), where the closed loop is in equilibrium.
        initial_state=dataclasses.replace(scenario.initial_state, q=scenario.reference.q, v=None),
    )
    diagram = MakeSuspendedPlatformDiagram(at_rest, loop="continuous")
    context = CreateScenarioContext(diagram, at_rest)
    A = Linearize(
        diagram, context, input_port_index=InputPortSelection.kNoInput, output_port_index=OutputPortSelection.kNoOutput
    ).A()
    poles = np.linalg.eigvals(A)
    return poles[np.lexsort((poles.imag, poles.real))]


def CraneClosedLoopModes(scenario: Scenario) -> list[SwingMode]:
    """The oscillatory modes of the crane scenario's closed loop (`CraneClosedLoopPoles`),
    lowest first: what a shaper with shaping.modes: closed_loop is designed for (the scenario
    check asks for the platform on). An unstable closed loop is refused: no shaper helps it."""
    poles = CraneClosedLoopPoles(scenario)
    if poles.real.max() > 1e-9:
        raise ValueError(
            f"shaping.modes: closed_loop: the closed loop is unstable (a pole at {poles[np.argmax(poles.real)]:.4g})"
        )
    modes = oscillatory_modes(poles)
    if not modes:
        raise ValueError("shaping.modes: closed_loop: the closed loop has no oscillatory mode to shape for")
    return modes


def AddWind(builder: DiagramBuilder, plant: MultibodyPlant, scenario: Scenario, *, gust: bool = False) -> WindBlock:
    """The scenario's wind and the drag it makes on platform and load, connected to the plant's
    applied-generalized-force input (the drag reads the plant's state; with wind.drag_update
    "sampled" through a ZeroOrderHold at the controller's rate); with `gust`, an extra wind input
    (`gust_W`, exported by the caller) is added to it."""
    source = builder.AddSystem(MakeWindSource(scenario.wind, scenario.duration))
    wind = source.get_output_port()
    gust_input = None
    if gust:
        total = builder.AddNamedSystem("wind_with_gust", Adder(2, 3))
        builder.Connect(wind, total.get_input_port(0))
        gust_input, wind = total.get_input_port(1), total.get_output_port()
    drag = builder.AddNamedSystem("aerodynamic_drag", AerodynamicDrag(plant, scenario.wind))
    builder.Connect(plant.get_state_output_port(), drag.get_state_input_port())
    builder.Connect(wind, drag.get_wind_input_port())
    forces = drag.get_generalized_forces_output_port()
    if scenario.wind.drag_update == "sampled":
        hold = builder.AddNamedSystem(
            "drag_hold", ZeroOrderHold(1.0 / scenario.controller.rate_hz, plant.num_velocities())
        )
        builder.Connect(forces, hold.get_input_port())
        forces = hold.get_output_port()
    builder.Connect(forces, plant.get_applied_generalized_force_input_port())
    return WindBlock(wind, forces, gust_input)


def AddPushInput(builder: DiagramBuilder) -> tuple[InputPort, OutputPort]:
    """A pass-through of extra spatial forces (the play session's push): its input is to be
    exported, its output summed into the plant's forces."""
    from pydrake.systems.primitives import PassThrough

    push = builder.AddNamedSystem("push", PassThrough(Value[List[ExternallyAppliedSpatialForce]]([])))
    return push.get_input_port(), push.get_output_port()


def SumSpatialForces(builder: DiagramBuilder, plant: MultibodyPlant, forces: list[OutputPort]) -> None:
    """Connects the spatial-force ports into the plant's applied-spatial-force input
    (summed by Drake's ExternallyAppliedSpatialForceMultiplexer when more than one)."""
    if len(forces) == 1:
        builder.Connect(forces[0], plant.get_applied_spatial_force_input_port())
        return
    mux = builder.AddNamedSystem("spatial_forces", ExternallyAppliedSpatialForceMultiplexer(len(forces)))
    for i, port in enumerate(forces):
        builder.Connect(port, mux.get_input_port(i))
    builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())


def HeldReference(scenario: Scenario, *, interactive: bool = False) -> np.ndarray | None:
    """The set point a controller holds itself (`AddPflController(reference=...)`): the
    scenario's constant x_ref() when its reference is constant (`Scenario.reference_is_constant`,
    the rule `AddReference` follows too) and no slider offset moves it (`interactive`); else None
    (the controller reads its `reference` input)."""
    return scenario.x_ref() if scenario.reference_is_constant and not interactive else None


def SampleWatch(scenario: Scenario, *, interactive: bool = False) -> float | None:
    """The divergence bound (`divergence_velocity`) the sampled controller tests each sample's
    state against itself (`PflController(divergence_velocity=)`), or None. Only where its input
    is the plant's whole true state (true-state feedback: not `observed`, whose estimator updates
    its own state at the samples beside it; no crane's trolley beside the chain; not play's
    session): then its update reads the very state the run's watch tests at each sample, so the
    test costs no Python call of its own there. `simulate.advance` leaves the samples to it only
    where it is the one system that updates a state at the samples (not beside a sampled drag's
    hold, say)."""
    whole_true_state = scenario.feedback == "true_state" and scenario.crane is None
    return float(scenario.divergence_velocity) if whole_true_state and not interactive else None


def AddReference(builder: DiagramBuilder, scenario: Scenario, crane: CranePorts | None = None) -> OutputPort:
    """A constant set point, or the sinusoidal reference as a TrajectorySource of the
    position's cubic Hermite interpolation and its derivative (q_ref, v_ref); with a crane whose
    acceleration the controller knows (crane.feed_forward and crane.hold_plumb), the set point
    that holds the load plumb under the commanded acceleration (`plumb_reference`). Constant
    exactly when `Scenario.reference_is_constant`, the rule `HeldReference` follows."""
    if scenario.reference_is_constant:
        source = ConstantVectorSource(scenario.x_ref())
    elif scenario.crane is not None and scenario.crane.holds_plumb(scenario.actuation):
        if crane is None:
            raise ValueError("AddReference: the crane's plumb set point needs its ports (AddCrane)")
        model = make_plant(scenario.mechanism)  # the controller's nominal model
        blend = scenario.crane.plumb_blend_time
        trajectory = plumb_reference(
            crane.command, model, model.CreateDefaultContext(), scenario.x_ref(), blend_time=blend
        )
        source = TrajectorySource(trajectory, output_derivative_order=1)
    else:
        n = scenario.num_joints
        f = scenario.reference_trajectory.frequency_hz
        step = min(0.01, 1 / (50 * f))  # at least 50 knots per period
        t = np.arange(0.0, scenario.duration + 1.0 + step, step)
        x = scenario.reference_at(t)
        source = TrajectorySource(
            PiecewisePolynomial.CubicHermite(t, x[:, :n].T, x[:, n:].T), output_derivative_order=1
        )
    return builder.AddNamedSystem("reference", source).get_output_port()


def AddPflController(
    builder: DiagramBuilder,
    scenario: Scenario,
    *,
    mode: str | None = None,
    name: str = CONTROLLER,
    hold: bool = False,
    mixer: bool = False,
    reference: np.ndarray | None = None,
    divergence_velocity: float | None = None,
) -> ControllerBlock:
    """The PFL law of the scenario (or of `mode`) on the controller's nominal model; with `hold`,
    the wrench is held by the controller itself at controller.rate_hz (its discrete state),
    otherwise it is a direct function of the inputs. With `mixer` (and `hold`), its update also
    allocates u to the scenario's thrusters and holds the commands (`thrust_command`). Given a
    constant `reference` (q_ref, v_ref), the controller holds it itself, so that its sampled
    update asks no port for it (`block.reference` is then None); otherwise the reference is its
    `reference` input. With `divergence_velocity` (and `hold`), its update tests each sample's
    state by the run's divergence rule and ends the simulation there (`SampleWatch`)."""
    if mixer and not hold:
        raise ValueError("AddPflController: the mixer runs in the controller's sample; it needs hold=True")
    params = scenario.controller if mode is None else dataclasses.replace(scenario.controller, mode=mode)
    period = 1.0 / scenario.controller.rate_hz if hold else None
    controller = builder.AddNamedSystem(
        name,
        PflController(
            scenario.model,
            params,
            period=period,
            thrusters=scenario.thrusters if mixer else None,
            has_base_acceleration=scenario.feeds_base_acceleration,
            reference=reference,
            divergence_velocity=divergence_velocity if hold else None,
        ),
    )
    return ControllerBlock(
        controller,
        controller.get_state_input_port(),
        None if reference is not None else controller.get_reference_input_port(),
        controller.get_wrench_output_port(),
        controller.get_thrust_command_output_port(),
    )


def AddImus(builder: DiagramBuilder, plant: MultibodyPlant, scenario: Scenario, *, with_noise: bool = True) -> ImuBlock:
    """The onboard IMUs on the plant (with their seeded noise unless `with_noise` is off)."""
    measurement, channels = add_imus(builder, plant, scenario.sensors, with_noise=with_noise)
    return ImuBlock(measurement, channels)


def MakeEstimatorModel(scenario: Scenario) -> Diagram:
    """The estimator's model: the controller's nominal plant, the ideal actuation and the
    noise-free IMUs, built from the same blocks. Input port `wrench`, output `measurement`. (With
    thrusters the estimator still models the commanded wrench as applied: it knows what it asked
    for, not what the rotors made.)"""
    builder = DiagramBuilder()
    plant = AddPlant(builder, scenario).plant
    actuation = AddPlatformActuation(builder, plant, scenario.mechanism)
    SumSpatialForces(builder, plant, [actuation.spatial_forces])
    builder.ExportInput(actuation.wrench, "wrench")
    builder.ExportOutput(AddImus(builder, plant, scenario, with_noise=False).measurement, "measurement")
    diagram = builder.Build()
    diagram.set_name("estimator_model")
    return diagram


def MakeEstimatorChainModel(model: Diagram, scenario: Scenario) -> ChainModel | None:
    """The estimator's model (MakeEstimatorModel) as one compiled function of its plant's chain,
    its actuation's propellers and its IMUs (drake_pfl/systems/chain_model.py), or None when its
    plant is not a chain that module writes."""
    plant = GetPlant(model)
    return ChainModel.from_plant(plant, propeller_infos(plant, scenario.mechanism), scenario.sensors)


def AddStateEstimator(
    builder: DiagramBuilder, scenario: Scenario, *, measurement: OutputPort, wrench: OutputPort
) -> EstimatorBlock:
    """The EKF on the nominal model, fed by the IMUs' readings and the held wrench."""
    est = scenario.estimator
    x0 = np.concatenate(
        (
            scenario.q0() if est.initial_q is None else np.asarray(est.initial_q, float),
            scenario.v0() if est.initial_v is None else np.asarray(est.initial_v, float),
        )
    )
    model = MakeEstimatorModel(scenario)
    estimator = builder.AddNamedSystem(
        ESTIMATOR,
        StateEstimator(
            model,
            scenario.sensors,
            est,
            period=1.0 / scenario.controller.rate_hz,
            x0=x0,
            chain_model=MakeEstimatorChainModel(model, scenario),
        ),
    )
    builder.Connect(measurement, estimator.get_measurement_input_port())
    builder.Connect(wrench, estimator.get_wrench_input_port())
    return EstimatorBlock(
        estimator,
        estimator.get_state_output_port(),
        estimator.get_estimate_output_port(),
        estimator.get_covariance_output_port(),
        estimator.get_skipped_samples_output_port(),
    )


def AddVisualization(
    builder,
    plant_block: PlantBlock,
    scenario: Scenario,
    meshcat: Meshcat,
    *,
    wrench: OutputPort,
    wind: OutputPort | None,
    thrust: OutputPort | None = None,
) -> None:
    """Drake's MeshcatVisualizer of the URDF's geometry and the overlay (force arrow, wind
    arrow, load trail, and with thrusters an arrow per rotor)."""
    MeshcatVisualizer.AddToBuilder(
        builder, plant_block.scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
    ).set_name("meshcat_visualizer")
    plant = plant_block.plant
    overlay = builder.AddNamedSystem(
        "meshcat_overlay",
        MeshcatOverlay(
            plant,
            scenario.mechanism,
            meshcat,
            with_wind=wind is not None,
            thrusters=scenario.thrusters if thrust is not None else None,
        ),
    )
    if thrust is not None:
        builder.Connect(thrust, overlay.get_thrust_input_port())
    builder.Connect(plant.get_body_poses_output_port(), overlay.get_body_poses_input_port())
    builder.Connect(wrench, overlay.get_wrench_input_port())
    if wind is not None:
        builder.Connect(wind, overlay.get_wind_input_port())


def MakeSuspendedPlatformDiagram(
    scenario: Scenario, meshcat: Meshcat | None = None, *, loop: str = "sampled", interactive: bool = False
) -> Diagram:
    """The diagram of `scenario`:
    - loop="sampled": the closed loop as simulated (the controller at controller.rate_hz);
    - loop="continuous": the controller feeding the actuation directly, on the true state (what
      `Linearize` differentiates);
    - loop="open": plant and actuation (and the scenario's wind), with the wrench as input.
    `interactive` (sampled only) adds the play session's inputs. Use `CreateScenarioContext` for a
    context with the scenario's plant parameters, seeds and initial state."""
    builder = DiagramBuilder()
    station = AddSuspendedPlatform(builder, scenario, meshcat, loop=loop, interactive=interactive)
    ExportStationPorts(builder, station)
    return _build(builder, station.name)


def AddSuspendedPlatform(
    builder: DiagramBuilder,
    scenario: Scenario,
    meshcat: Meshcat | None = None,
    *,
    loop: str = "sampled",
    interactive: bool = False,
) -> StationPorts:
    """The systems of `MakeSuspendedPlatformDiagram` added into `builder`, and the ports it exports,
    by name (`ExportStationPorts` exports them): for a caller that adds systems of its own beside
    them, in one flat diagram (`build_run` adds its loggers: a diagram one level deeper costs the
    integrator's vector arithmetic a lookup per level, docs/performance.md)."""
    if loop not in LOOPS:
        raise ValueError(f"loop is {loop!r}; allowed values: {', '.join(LOOPS)}")
    if loop == "continuous" and scenario.feedback != "true_state":
        raise ValueError(f"feedback: {scenario.feedback} needs the sampled loop (the estimator is discrete)")
    if interactive and loop != "sampled":
        raise ValueError("interactive needs loop='sampled'")
    inputs, outputs = {}, {}

    def export(port, name):
        outputs[name] = port

    def export_input(port, name):
        inputs.setdefault(name, []).append(port)

    plant_block = AddPlant(builder, scenario, with_scene_graph=meshcat is not None)
    plant, mechanism = plant_block.plant, scenario.mechanism
    # With thrusters, the sampled controller allocates and holds their commands (its mixer).
    mixer = loop == "sampled" and scenario.actuation == "thrusters"
    actuation = AddActuation(builder, plant, scenario, mixer=mixer)
    forces = []
    if actuation is not None:
        for name, port in actuation.outputs.items():
            export(port, name)
        forces.append(actuation.spatial_forces)
    wind = None
    if interactive:
        wind = AddWind(builder, plant, scenario, gust=True)
        export_input(wind.gust, "gust_W")
        push_input, push = AddPushInput(builder)
        export_input(push_input, "push")
        forces.append(push)
    elif not scenario.wind.is_calm():
        wind = AddWind(builder, plant, scenario)
    SumSpatialForces(builder, plant, forces)
    plant_state = plant.get_state_output_port()
    crane = None
    if scenario.crane is not None:
        crane = AddCrane(builder, plant, scenario)
        export(plant_state, "crane_state")
        export(crane.trolley_command, "trolley_command")
        export(crane.trolley_state, "trolley_state")
        export(crane.drive_force, "drive_force")
        # The chain's (q, v) below the trolley: what the 5-DOF controller acts on.
        plant_state = AddJointStateSelector(builder, plant, mechanism.joints, name="chain_state")
    export(plant_state, "state")
    if wind is not None:
        export(wind.wind_velocity_W, "wind_velocity_W")

    if loop == "open":
        if actuation is None:
            raise ValueError("loop='open' needs an actuation (actuation: none has no wrench input)")
        export_input(actuation.wrench, "wrench")
        if actuation.state is not None:
            builder.Connect(plant_state, actuation.state)
        return StationPorts(f"{scenario.model}_open_loop", inputs, outputs)

    modes = CONTROLLER_MODES if interactive else (scenario.controller.mode,)
    # A constant set point is held by the controllers themselves (no port evaluation per sample);
    # the station's `reference` output is the same constant. The sliders' offset moves it.
    held_reference = HeldReference(scenario, interactive=interactive)
    # The sampled loop's hold: the controller's own (no extra system or event).
    controllers = [
        AddPflController(
            builder,
            scenario,
            mode=mode,
            name=CONTROLLER if not interactive else f"{CONTROLLER}_{mode}",
            hold=loop == "sampled",
            mixer=mixer,
            reference=held_reference,
            divergence_velocity=SampleWatch(scenario, interactive=interactive),
        )
        for mode in modes
    ]
    # A held set point is reported by the controller's own `reference` output (no source system).
    reference = (
        AddReference(builder, scenario, crane)
        if held_reference is None
        else controllers[0].controller.get_reference_output_port()
    )
    if interactive:
        total = builder.AddNamedSystem("reference_with_offset", Adder(2, 2 * scenario.num_joints))
        builder.Connect(reference, total.get_input_port(0))
        export_input(total.get_input_port(1), "reference_offset")
        reference = total.get_output_port()
        thrust_command = None
        switch = builder.AddNamedSystem(CONTROLLER_SWITCH, PortSwitch(mechanism.num_outputs))
        for mode, block in zip(modes, controllers):
            builder.Connect(block.wrench, switch.DeclareInputPort(mode))
        export_input(switch.get_port_selector_input_port(), "controller_select")
        wrench = switch.get_output_port()
        if mixer:  # the selected controller's thrust commands, by the same selector
            thrust_switch = builder.AddNamedSystem(f"{CONTROLLER_SWITCH}_thrust", PortSwitch(scenario.thrusters.count))
            for mode, block in zip(modes, controllers):
                builder.Connect(block.thrust_command, thrust_switch.DeclareInputPort(mode))
            export_input(thrust_switch.get_port_selector_input_port(), "controller_select")
            thrust_command = thrust_switch.get_output_port()
    else:
        wrench = controllers[0].wrench
        thrust_command = controllers[0].thrust_command  # None without the mixer
    for block in controllers:
        if block.reference is not None:  # else the controller holds the same constant (held_reference)
            builder.Connect(reference, block.reference)
    if mixer:
        builder.Connect(thrust_command, actuation.thrust_command)
        export(thrust_command, "thrust_command")
    elif actuation is not None:
        builder.Connect(wrench, actuation.wrench)
    export(wrench, "wrench")
    export(reference, "reference")
    if meshcat is not None:
        AddVisualization(
            builder,
            plant_block,
            scenario,
            meshcat,
            wrench=wrench,
            wind=None if wind is None else wind.wind_velocity_W,
            thrust=None if actuation is None else actuation.outputs.get("thrust"),
        )

    state = plant_state
    if scenario.feedback != "true_state":
        imus = AddImus(builder, plant, scenario)
        estimator = AddStateEstimator(builder, scenario, measurement=imus.measurement, wrench=wrench)
        export(estimator.state, "estimated_state")
        export(estimator.estimate, "estimate")
        export(estimator.covariance, "estimator_covariance")
        export(estimator.skipped_samples, "skipped_samples")
        if scenario.feedback == "estimated":
            state = estimator.state
    for block in controllers:
        builder.Connect(state, block.state)
        if scenario.feeds_base_acceleration:
            builder.Connect(crane.trolley_acceleration_W, block.controller.get_base_acceleration_input_port())
    if actuation is not None and actuation.state is not None:
        builder.Connect(state, actuation.state)
    return StationPorts(f"{scenario.model}_{'play' if interactive else 'closed_loop'}", inputs, outputs)


def _build(builder: DiagramBuilder, name: str) -> Diagram:
    diagram = builder.Build()
    diagram.set_name(name)
    return diagram


def GetPlant(diagram: Diagram) -> MultibodyPlant:
    """The simulated plant of a diagram made by `MakeSuspendedPlatformDiagram`."""
    return diagram.GetSubsystemByName(PLANT)


def ControllerSelection(diagram: Diagram, mode: str):
    """The value for the interactive diagram's `controller_select` input that applies the
    controller `mode`."""
    return diagram.GetSubsystemByName(CONTROLLER_SWITCH).GetInputPort(mode).get_index()


def SetScenarioState(diagram: Diagram, context, scenario: Scenario, x=None) -> None:
    """Writes the scenario's plant parameters and its initial state (or the state `x`) into
    `context`, the diagram's own context (maybe inside a larger one)."""
    plant = GetPlant(diagram)
    plant_context = diagram.GetMutableSubsystemContext(plant, context)
    apply_plant_parameters(plant, plant_context, scenario.plant)
    if x is None:
        x = np.concatenate((scenario.q0(), scenario.v0()))
    if scenario.crane is None:
        plant.SetPositionsAndVelocities(plant_context, x)
        return
    # The crane plant: the chain's joints by name, the trolley at the move's start, at rest.
    apply_crane_parameters(plant, plant_context, scenario.crane)
    n = scenario.num_joints
    for joint_name, q, v in zip(scenario.mechanism.joints, x[:n], x[n:]):
        joint = plant.GetJointByName(joint_name)
        joint.set_angle(plant_context, q)
        joint.set_angular_rate(plant_context, v)
    for joint_name, p in zip(("trolley_x", "trolley_y"), scenario.trolley_move.start):
        joint = plant.GetJointByName(joint_name)
        joint.set_translation(plant_context, p)
        joint.set_translation_rate(plant_context, 0.0)


def CreateScenarioContext(diagram: Diagram, scenario: Scenario, x=None):
    """A context of `diagram` with the scenario's plant parameters, its random_seed for every
    random source (sensor noise, turbulence) and its initial state (or the state `x`)."""
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    SetScenarioState(diagram, context, scenario, x)
    return context
