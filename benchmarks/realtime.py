"""Speed of the closed loop relative to the plant alone, and the floors under it.

    python benchmarks/realtime.py [--repeats 6] [--duration T] [--profile N] [--no-estimated]

Every figure of case A (diagrams/case_a.yaml, 30 s) is a wall time and its ratio to the
baseline measured in the same run: the plant alone (same URDF, no control, no actuation,
the scenario's integrator: RK3, error-controlled, max step 1 ms). The configurations are
run interleaved, `--repeats` rounds, and the best of each is kept, so that a passing load
spike does not land on one figure only; the targets are judged on those best figures and on the
median of each round's ratio to that round's own baseline (a slow spell then hits both), over
six rounds by default: on the shared 2-core host, with three, rounds of the same code have given
the thruster loop 1.20 x (below its floor) and 3.21 x, and its best 1.58 to 2.29 x from run to run
(docs/performance.md, 'This round').
Printed with the machine (CPU model, cores) and its load average before and after: absolute
times depend on both, ratios much less.

  floors         plant + actuation + a C++ ZeroOrderHold at 1 kHz (fed a constant);
                 the same with a trivial Python LeafSystem at 1 kHz instead of the hold
                 (reads the state, sets a wrench of zeros): what any Python controller
                 pays at least; and the four thrusters' motors, limits and rotors (Drake's
                 C++ systems, as the thruster loop has them) fed a constant command through a
                 C++ hold: the floor under the thruster loop's same target. Every
                 configuration with events takes simulate()'s largest step, a hair above the
                 period (no sliver steps; the plant alone has no events)
  simulate()     the closed loop of `drake_pfl.studies.simulate.simulate` (whatever the
                 builder wires today, loggers and divergence monitor included); also on the
                 four thrusters (diagrams/case_a_thrusters.yaml, the same 30 s), which the
                 thrusters issue asks to stay within the same target
  own hold       plant + actuation + PflController(period=...) with no separate hold,
                 holding the constant set point, state and wrench logged at the period
                 through one Multiplexer (as the builder does; before this round the
                 reference was a port and logged too), without and with a per-step Python
                 monitor like simulate()'s
  per call       PflController.CalcWrench on the float path: the compiled kernel (numba) and
                 the Python lean path it falls back to (its reference)
  numba          simulate() with the compiled kernels against the same run with
                 DRAKE_PFL_NO_NUMBA (Python float paths), in the same process; and the
                 kernels' cold start in fresh processes: compiled from scratch (an empty
                 numba cache) and loaded from the on-disk cache

Then the same configurations (the floors, both simulate() loops and the own hold) interleaved:
all advanced in turn `--chunk` simulated seconds at a time (0.25 s: tens of milliseconds of
CPU), `--sweeps` sweeps of the whole duration, each configuration built afresh per sweep; each
sweep's figure is a configuration's total CPU time over the plant alone's in that sweep. On a
shared host a slow spell lasts seconds to minutes: whole runs one after another each meet
their own, so their best-of figures scatter by tens of percent from run to run (1.72 and 2.13
for the thruster loop an hour apart), while a spell that lasts longer than a few chunks hits
every configuration alike. The targets are judged on the median of the sweeps as well.

Then `max_step_size` equal to the controller period (the scenario default) against a
hair above it, period * (1 + 1e-9), on the own-hold loop: step counts and the largest
state difference over the run. `--profile N` prints the N most expensive functions
(cProfile, by own time) of one simulate() run. Also the same case A on estimated state
(diagrams/case_a_estimated.yaml: simulated IMUs and the EKF in the loop), the estimator's
cost per step and its model's per call (f and h through the model diagram and on the compiled
chain model, and the chain model's fused prediction: Heun's step and h in one call, what the
estimator calls once per sample), and the estimated loop's floor: the same loop fed back through a no-op estimator
(`NoOpEstimator`: it evaluates the IMUs' readings and the wrench at each sample, as the EKF does,
and holds the true state), with and without the sensor noise, unless --no-estimated.
"""

import argparse
import copy
import cProfile
import io
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from machine_info import load_average, machine
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, ZeroOrderHold

from drake_pfl.builder import AddActuation, AddPlant, HeldReference
from drake_pfl.model import add_mechanism
from drake_pfl.scenario import load_scenario
from drake_pfl.studies.simulate import MAX_STEP_HAIR, add_loggers, advance, build_run, simulate, take_up_kernels
from drake_pfl.systems.pfl_controller import PflController
from drake_pfl.systems.platform_actuation import MakePlatformActuation

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"
CASE_A = DIAGRAMS / "case_a.yaml"
CASE_A_ESTIMATED = DIAGRAMS / "case_a_estimated.yaml"
CASE_A_THRUSTERS = DIAGRAMS / "case_a_thrusters.yaml"  # case A on the four thrusters


class TrivialController(LeafSystem):
    """A Python LeafSystem updated every `period` that reads the state and sets a wrench
    of zeros: the floor of any Python controller."""

    def __init__(self, num_states: int, num_wrench: int, period: float):
        super().__init__()
        self.set_name("trivial_controller")
        self._state_port = self.DeclareVectorInputPort("state", num_states)
        index = self.DeclareDiscreteState(num_wrench)
        self._zeros = np.zeros(num_wrench)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)
        self._wrench_port = self.DeclareStateOutputPort("wrench", index)

    def get_state_input_port(self):
        return self._state_port

    def get_wrench_output_port(self):
        return self._wrench_port

    def _Update(self, context, discrete_state):
        self._state_port.Eval(context)
        discrete_state.set_value(0, self._zeros)


def _plant_and_actuation(builder, scenario):
    plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
    add_mechanism(plant, scenario.mechanism)
    plant.Finalize()
    actuation = builder.AddSystem(MakePlatformActuation(plant, scenario.mechanism))
    builder.Connect(plant.get_body_poses_output_port(), actuation.GetInputPort("body_poses"))
    builder.Connect(actuation.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
    return plant, actuation


def build(scenario, kind: str):
    """(diagram, plant) of one benchmark configuration."""
    period = 1.0 / scenario.controller.rate_hz
    n_u = scenario.mechanism.num_outputs
    builder = DiagramBuilder()
    if kind == "plant":
        plant = builder.AddNamedSystem("plant", MultibodyPlant(time_step=0.0))
        add_mechanism(plant, scenario.mechanism)
        plant.Finalize()
        return builder.Build(), plant
    if kind == "zoh_thrusters":  # the thrusters' motors, limits and rotors fed a constant command
        plant = AddPlant(builder, scenario).plant
        motors = AddActuation(builder, plant, scenario, mixer=True)
        builder.Connect(motors.spatial_forces, plant.get_applied_spatial_force_input_port())
        count = scenario.thrusters.count
        source = builder.AddSystem(ConstantVectorSource(np.full(count, 0.25 * scenario.thrusters.max_thrust)))
        zoh = builder.AddSystem(ZeroOrderHold(period, count))
        builder.Connect(source.get_output_port(), zoh.get_input_port())
        builder.Connect(zoh.get_output_port(), motors.thrust_command)
        return builder.Build(), plant
    plant, actuation = _plant_and_actuation(builder, scenario)
    if kind == "zoh":
        source = builder.AddSystem(ConstantVectorSource(np.zeros(n_u)))
        zoh = builder.AddSystem(ZeroOrderHold(period, n_u))
        builder.Connect(source.get_output_port(), zoh.get_input_port())
        wrench = zoh.get_output_port()
    elif kind == "python":
        trivial = builder.AddSystem(TrivialController(plant.num_multibody_states(), n_u, period))
        builder.Connect(plant.get_state_output_port(), trivial.get_state_input_port())
        wrench = trivial.get_wrench_output_port()
    elif kind == "own_hold":
        controller = builder.AddNamedSystem(
            "pfl_controller",
            PflController(scenario.model, scenario.controller, period=period, reference=HeldReference(scenario)),
        )
        builder.Connect(plant.get_state_output_port(), controller.get_state_input_port())
        wrench = controller.get_wrench_output_port()
        outputs = {"state": plant.get_state_output_port(), "wrench": wrench}
        add_loggers(builder, outputs, dict.fromkeys(outputs, period))  # one logger, as build_run's
    else:
        raise ValueError(kind)
    builder.Connect(wrench, actuation.GetInputPort("wrench"))
    return builder.Build(), plant


def prepare(scenario, kind: str, *, monitor=False, max_step_size=None):
    """(simulator, plant, the plant's context) of one benchmark configuration, its state set,
    not yet initialized."""
    diagram, plant = build(scenario, kind)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, scenario.q0())
    simulator = Simulator(diagram, context)
    ApplySimulatorConfig(scenario.simulator, simulator)
    if max_step_size is None and kind != "plant":  # as simulate() does (see below): no sliver steps
        max_step_size = scenario.simulator.max_step_size * (1 + MAX_STEP_HAIR)
    if max_step_size is not None:
        simulator.get_mutable_integrator().set_maximum_step_size(max_step_size)
    if monitor:  # like simulate()'s: a Python callback at every step, a check every 10 ms
        next_check = [0.0]
        succeeded = EventStatus.Succeeded()

        def check(root_context):
            if root_context.get_time() >= next_check[0]:
                next_check[0] = root_context.get_time() + 0.01
                np.isfinite(plant.GetPositionsAndVelocities(plant_context)).all()
            return succeeded

        simulator.set_monitor(check)
    return simulator, plant, plant_context


def run(scenario, kind: str, *, monitor=False, max_step_size=None, sample_period=None):
    """(wall, CPU) time [s], steps taken and (with sample_period) the plant state at
    each multiple of it."""
    simulator, plant, plant_context = prepare(scenario, kind, monitor=monitor, max_step_size=max_step_size)
    times = (
        [scenario.duration]
        if sample_period is None
        else np.arange(sample_period, scenario.duration + 0.5 * sample_period, sample_period)
    )
    states = []
    start, start_cpu = time.perf_counter(), time.process_time()
    simulator.Initialize()
    for t in times:
        simulator.AdvanceTo(t)
        states.append(plant.GetPositionsAndVelocities(plant_context))
    times = (time.perf_counter() - start, time.process_time() - start_cpu)
    return times, simulator.get_num_steps_taken(), np.array(states)


def run_simulate(scenario, t_final=None):
    """(wall, CPU) time [s] of `simulate(scenario=...)`'s run to t_final (default: its
    duration): its own wall time (`advance`'s), and the process time of the call less that of a
    call for two samples (build and bookkeeping). Raises unless the run completed (a diverged
    run's time says nothing of the loop's speed)."""
    start = time.process_time()
    simulate(scenario=scenario, t_final=2.0 / scenario.controller.rate_hz)
    overhead = time.process_time() - start
    start = time.process_time()
    result = simulate(scenario=scenario, t_final=t_final)
    cpu = time.process_time() - start - overhead
    if result.outcome != "completed":
        raise RuntimeError(f"the benchmarked run ended {result.outcome}: {result.reason}")
    return result.wall_time_s, cpu


def interleaved(configurations: dict, duration: float, period: float, *, chunk: float = 0.25, sweeps: int = 3):
    """CPU time of each of `configurations` ({name: a function building a fresh one and
    returning its stepper, a function advancing it to a time}; the first is the baseline), all
    over `duration` simulated seconds, advanced in turn `chunk` simulated seconds at a time in
    this process: a slow spell of the machine that lasts longer than a few chunks (tens of
    milliseconds) then hits every configuration alike, where whole runs one after another each
    meet their own. `chunk` must be a whole number of controller periods (`period`), so that
    every turn ends at a sample (elsewhere the loops would take a sliver step there that a whole
    run does not); the last turn ends at `duration`, rounded to a sample. Each sweep builds every
    configuration afresh (simulate()'s loops taking their kernels up at the start, as a run of
    the whole duration does: `simulate_stepper`). Returns, per sweep, {name: its total CPU time / the baseline's};
    the chunk-by-chunk ratios of all sweeps ({name: [...]}, the spread that the totals average
    out); and the baseline's total CPU time [s] per sweep."""
    per_chunk_samples = round(chunk / period)
    if per_chunk_samples < 1 or abs(per_chunk_samples * period - chunk) > 1e-9 * chunk:
        raise ValueError(f"--chunk is {chunk:g} s; allowed: a whole number of controller periods of {period:g} s")
    samples = round(duration / period)
    ends = [min(k, samples) * period for k in range(per_chunk_samples, samples + per_chunk_samples, per_chunk_samples)]
    names = list(configurations)
    baseline = names[0]
    per_sweep, per_chunk, baseline_cpu = [], {name: [] for name in names[1:]}, []
    for _ in range(sweeps):
        steppers = {name: make() for name, make in configurations.items()}
        total = dict.fromkeys(names, 0.0)
        for k, t in enumerate(ends):
            order = names[k % len(names) :] + names[: k % len(names)]  # each configuration leads in turn
            spent = {}
            for name in order:
                start = time.process_time()
                steppers[name](t)
                spent[name] = time.process_time() - start
                total[name] += spent[name]
            for name in names[1:]:
                per_chunk[name].append(spent[name] / spent[baseline])
        per_sweep.append({name: total[name] / total[baseline] for name in names[1:]})
        baseline_cpu.append(total[baseline])
    return per_sweep, per_chunk, baseline_cpu


def configuration_stepper(scenario, kind: str, **options):
    """The stepper of a `build` configuration (as `run` sets it up): initialized, advancing its
    Simulator; raises if it stops short of the time asked."""
    simulator = prepare(scenario, kind, **options)[0]
    simulator.Initialize()
    return lambda t: _advance_or_raise(simulator, t, kind)


def _advance_or_raise(simulator, t, what: str) -> None:
    """simulator.AdvanceTo(t), raising unless it reached t (a watch stopped it, say)."""
    status = simulator.AdvanceTo(t)
    if status.reason() != SimulatorStatus.ReturnReason.kReachedBoundaryTime:
        raise RuntimeError(f"{what}: stopped: {status.FormatMessage()}")


def simulate_stepper(scenario):
    """The stepper of simulate()'s loop of `scenario` (`build_run`) over its duration: its first
    call takes the kernels up as simulate() does for that duration (`take_up_kernels`) and goes
    through `advance`, which initializes the run and installs simulate()'s watch (the per-step
    monitor), the later ones through the run's Simulator, the watch still installed; raises if
    the run stops short."""
    run_ = build_run(scenario)
    started = []

    def step(t):
        if not started:
            started.append(True)
            take_up_kernels(run_, scenario.duration)
            outcome = advance(run_, t)
            if outcome.outcome != "completed":
                raise RuntimeError(f"the benchmarked run ended {outcome.outcome}: {outcome.reason}")
            return
        _advance_or_raise(run_.simulator, t, "the benchmarked run")

    return step


def controller_cost_us(scenario, calls=5000, *, python=False) -> float:
    """CPU time [us] of one PflController.CalcWrench call (the float path: the compiled kernel,
    or with `python` the Python lean path it falls back to)."""
    controller = PflController(scenario.model, scenario.controller)
    if not python:
        controller.use_compiled_kernel()  # (a run takes it up after COMPILE_AFTER_CALLS samples)
    calc = controller._calc_wrench_python if python else controller.CalcWrench
    x = np.concatenate((scenario.q0(), np.full(scenario.num_joints, 0.1)))
    x_ref = scenario.x_ref()
    calc(x, x_ref)  # compiles (or loads) the kernel
    start = time.process_time()
    for _ in range(calls):
        calc(x, x_ref)
    return (time.process_time() - start) / calls * 1e6


def without_numba(fn):
    """fn() with the Python float paths (DRAKE_PFL_NO_NUMBA, kernels forgotten and restored)."""
    from drake_pfl.systems import pfl_controller, thrusters

    saved = {module: dict(module._COMPILED) for module in (pfl_controller, thrusters)}
    os.environ["DRAKE_PFL_NO_NUMBA"] = "1"
    try:
        for module in saved:
            module._COMPILED.clear()
        return fn()
    finally:
        del os.environ["DRAKE_PFL_NO_NUMBA"]
        for module, compiled in saved.items():
            module._COMPILED.clear()
            module._COMPILED.update(compiled)


COLD_START = """
import time
start = time.perf_counter()
import numpy as np
from drake_pfl.systems.pfl_controller import PflController, PflControllerParams
from drake_pfl.systems.thrusters import ThrustAllocation, four_thrusters
imported = time.perf_counter()
controller = PflController("suspended_platform", PflControllerParams())
allocation = ThrustAllocation("suspended_platform", four_thrusters())
controller.use_compiled_kernel()
allocation.use_compiled_kernel()
built = time.perf_counter()
x = np.full(10, 0.1)
controller.CalcWrench(x, np.zeros(10))
allocation.CalcThrustCommand(np.ones(3), x)
print(imported - start, built - imported, time.perf_counter() - built)
"""


def cold_start_s(cache_dir: str, *, numba: bool = True) -> tuple[float, float, float]:
    """(import, construction, first calls) [s] of a fresh process with numba's cache in
    `cache_dir` (empty: the kernels are compiled; filled: they are loaded), or without numba."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    if not numba:
        env["DRAKE_PFL_NO_NUMBA"] = "1"
    out = subprocess.run([sys.executable, "-c", COLD_START], env=env, capture_output=True, text=True, check=True)
    return tuple(float(v) for v in out.stdout.split())


def estimator_cost_us(scenario, calls=300, *, compiled=False) -> tuple[float, float]:
    """The EKF step's cost [us], alone: a plain step, and one that refreshes the
    Jacobians. The estimator's state and inputs are those of the closed loop after 10
    samples (a stored Jacobian basis, the controller's wrench, noisy readings), its
    inputs fixed, so upstream systems are not counted; each call sets the sample index
    (which invalidates the cached step) and evaluates the step. `compiled`: with the
    compiled kernels (numba: the update, and f, h and the Jacobian basis on the chain model)
    taken up first, else on the numpy path and the model diagram."""
    from drake_pfl.builder import ESTIMATOR, CreateScenarioContext, MakeSuspendedPlatformDiagram

    diagram = MakeSuspendedPlatformDiagram(scenario)
    loop_context = CreateScenarioContext(diagram, scenario)
    Simulator(diagram, loop_context).AdvanceTo(10.5 / scenario.controller.rate_hz)
    estimator = diagram.GetSubsystemByName(ESTIMATOR)
    if compiled and not estimator.use_compiled_kernel():
        return float("nan"), float("nan")
    estimator_loop_context = estimator.GetMyContextFromRoot(loop_context)
    context = estimator.CreateDefaultContext()
    context.SetTimeStateAndParametersFrom(estimator_loop_context)
    for port in (estimator.get_measurement_input_port(), estimator.get_wrench_input_port()):
        port.FixValue(context, port.Eval(estimator_loop_context))
    period = scenario.estimator.jacobian_period
    refresh = estimator.get_sample_index(context) // period * period  # a multiple: refreshes
    costs = []
    for k in (refresh + 1, refresh):  # (with period 1 both refresh)
        start = time.perf_counter()
        for _ in range(calls):
            estimator.set_sample_index(context, k)
            estimator.eval_step(context)
        costs.append((time.perf_counter() - start) / calls * 1e6)
    return costs[0], costs[1]


def model_cost_us(scenario, calls=2000) -> tuple[float, float, float, float, float]:
    """f and h of the estimator's model per call [us], best of 3 rounds of `calls` at one random
    state and wrench: through the model diagram (the estimator's `_f`, `_h`), then on the
    compiled chain model, with its fused prediction (`ChainModel.predict`: Heun's step and h, what
    the estimator calls once per sample), nan without numba or without a chain model."""
    from drake_pfl.builder import MakeEstimatorChainModel, MakeEstimatorModel
    from drake_pfl.systems.state_estimator import StateEstimator

    model = MakeEstimatorModel(scenario)
    chain = MakeEstimatorChainModel(model, scenario)
    estimator = StateEstimator(model, scenario.sensors, scenario.estimator, period=1e-3, x0=np.zeros(10))
    rng = np.random.default_rng(0)
    x, u = rng.uniform(-0.5, 0.5, 10), rng.uniform(-100.0, 100.0, 3)
    estimator._wrench_fixed.GetMutableData().get_mutable_value().SetFromVector(u)
    fns = [lambda: estimator._f(x), lambda: estimator._h(x)]
    if chain is not None and chain.use_compiled_kernel():
        T = 1.0 / scenario.controller.rate_hz
        fns += [lambda: chain.f(x, u), lambda: chain.h(x, u), lambda: chain.predict(x, u, T)]
    costs = []
    for fn in fns:
        best = np.inf
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(calls):
                fn()
            best = min(best, time.perf_counter() - start)
        costs.append(best / calls * 1e6)
    return tuple(costs + [float("nan")] * (5 - len(costs)))


def run_estimated(scenario, *, numpy_ekf=False) -> np.ndarray:
    """(wall, CPU) [s] of `simulate()` on estimated state; `numpy_ekf`: the EKF's update kept
    on its numpy path and f, h on the model diagram throughout (its countdown set beyond the run,
    which `take_up_kernels` leaves alone; else the compiled update and chain model from the first
    sample, as a 30 s run takes them up)."""
    from drake_pfl.systems import state_estimator

    after = state_estimator.COMPILE_AFTER_SAMPLES
    if numpy_ekf:
        state_estimator.COMPILE_AFTER_SAMPLES = 10**12
    try:
        cpu = time.process_time()
        wall = simulate(scenario=scenario).wall_time_s
        return np.array([wall, time.process_time() - cpu])
    finally:
        state_estimator.COMPILE_AFTER_SAMPLES = after


class NoOpEstimator(LeafSystem):
    """A stand-in for the EKF: at each sample it evaluates the IMUs' readings and the wrench (as
    the EKF does, so the sensing chain and its noise run) and holds the true state it is fed,
    for the controller: what any estimator in this diagram pays before its own arithmetic. Its
    `state` is the true state of the last sample (held: one sample late, unlike the EKF's
    x̂_k|k), which changes the trajectory a little, not the cost."""

    def __init__(self, num_readings: int, num_inputs: int, nx: int, period: float):
        super().__init__()
        self._readings = self.DeclareVectorInputPort("measurement", num_readings)
        self._wrench = self.DeclareVectorInputPort("wrench", num_inputs)
        self._true_state = self.DeclareVectorInputPort("true_state", nx)
        self._x = self.DeclareDiscreteState(nx)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)
        self._state = self.DeclareStateOutputPort("state", self._x)

    def get_measurement_input_port(self):
        return self._readings

    def get_wrench_input_port(self):
        return self._wrench

    def get_true_state_input_port(self):
        return self._true_state

    def get_state_output_port(self):
        return self._state

    def _Update(self, context, discrete_state):
        self._readings.Eval(context)
        self._wrench.Eval(context)
        discrete_state.set_value(self._x, self._true_state.Eval(context))


def estimated_floor_us(scenario, duration: float, repeats: int) -> dict[str, float]:
    """CPU us per sample (best of `repeats`, after COMPILE_AFTER_SAMPLES samples so that the
    kernels are in use) of the estimated loop's floor: the builder's plant, ideal actuation,
    controller (own hold) and reference, fed back through `NoOpEstimator` reading the builder's
    IMUs with their noise (`AddImus`), and without the noise; against the loop on true state
    built the same way."""
    from pydrake.common import RandomGenerator

    from drake_pfl.builder import (
        AddImus,
        AddPflController,
        AddPlant,
        AddPlatformActuation,
        AddReference,
        HeldReference,
        SumSpatialForces,
    )
    from drake_pfl.systems.state_estimator import COMPILE_AFTER_SAMPLES

    period = 1.0 / scenario.controller.rate_hz
    start = (COMPILE_AFTER_SAMPLES + 200) * period

    def build_floor(kind):
        builder = DiagramBuilder()
        plant = AddPlant(builder, scenario).plant
        actuation = AddPlatformActuation(builder, plant, scenario.mechanism)
        SumSpatialForces(builder, plant, [actuation.spatial_forces])
        controller = AddPflController(builder, scenario, hold=True, reference=HeldReference(scenario))
        if controller.reference is not None:
            builder.Connect(AddReference(builder, scenario), controller.reference)
        builder.Connect(controller.wrench, actuation.wrench)
        state = plant.get_state_output_port()
        if kind != "true state":
            imus = AddImus(builder, plant, scenario, with_noise=kind == "IMUs with noise")
            n = state.size()
            stand_in = builder.AddNamedSystem(
                "no_op_estimator", NoOpEstimator(imus.measurement.size(), controller.wrench.size(), n, period)
            )
            builder.Connect(imus.measurement, stand_in.get_measurement_input_port())
            builder.Connect(controller.wrench, stand_in.get_wrench_input_port())
            builder.Connect(state, stand_in.get_true_state_input_port())
            state = stand_in.get_state_output_port()
        builder.Connect(state, controller.state)
        for port in (plant.get_state_output_port(), controller.wrench):
            LogVectorOutput(port, builder, publish_period=period)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        config = copy.copy(scenario.simulator)
        config.max_step_size = period * (1 + MAX_STEP_HAIR)  # as simulate() sets it
        ApplySimulatorConfig(config, simulator)
        context = simulator.get_mutable_context()
        diagram.SetRandomContext(context, RandomGenerator(scenario.random_seed))
        plant.SetPositionsAndVelocities(
            plant.GetMyMutableContextFromRoot(context), np.concatenate((scenario.q0(), scenario.v0()))
        )
        controller.controller.use_compiled_kernel()
        return simulator

    kinds = ("true state", "IMUs without noise", "IMUs with noise")
    best = dict.fromkeys(kinds, np.inf)
    for _ in range(repeats):
        for kind in kinds:
            simulator = build_floor(kind)
            simulator.AdvanceTo(start)
            cpu = time.process_time()
            simulator.AdvanceTo(start + duration)
            best[kind] = min(best[kind], (time.process_time() - cpu) / (duration / period) * 1e6)
    return best


def profile_simulate(scenario, top: int) -> str:
    profiler = cProfile.Profile()
    profiler.enable()
    simulate(scenario=scenario)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=6)
    parser.add_argument(
        "--profile", type=int, default=0, metavar="N", help="print the N top functions of a simulate() run"
    )
    parser.add_argument("--no-estimated", action="store_true", help="skip the estimated-state loop")
    parser.add_argument("--sweeps", type=int, default=3, help="sweeps of the interleaved figures")
    parser.add_argument(
        "--chunk", type=float, default=0.25, help="simulated seconds per turn of the interleaved figures"
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="T",
        help="simulated seconds of case A (default: its 30 s); shorter runs and more repeats catch quieter moments",
    )
    args = parser.parse_args()
    scenario = load_scenario(CASE_A)
    if args.duration is not None:
        scenario.duration = args.duration
    thrusters = load_scenario(CASE_A_THRUSTERS)
    thrusters.duration = scenario.duration
    controller_cost_us(scenario, calls=1)  # numba's import and the kernel's load, once per process
    T = scenario.duration
    period = 1.0 / scenario.controller.rate_hz
    print(f"machine: {machine()}; load average {load_average()}")
    print(
        f"case A, {T:g} s simulated, {scenario.simulator.integration_scheme}, "
        f"max step {scenario.simulator.max_step_size:g} s, accuracy {scenario.simulator.accuracy:g}, "
        f"controller {scenario.controller.mode} at {scenario.controller.rate_hz:g} Hz, best of {args.repeats}"
    )
    configurations = {
        "plant alone (baseline)": lambda: run(scenario, "plant")[0],  # (wall, CPU)
        "floor: + actuation + C++ ZOH 1 kHz": lambda: run(scenario, "zoh")[0],
        "floor: + actuation + trivial Python 1 kHz": lambda: run(scenario, "python")[0],
        "floor: + thruster motors + C++ ZOH 1 kHz": lambda: run(thrusters, "zoh_thrusters")[0],
        "closed loop, simulate()": lambda: run_simulate(scenario),
        "closed loop, simulate(), no numba": lambda: without_numba(lambda: run_simulate(scenario)),
        "closed loop, simulate(), thrusters": lambda: run_simulate(thrusters),
        "closed loop, own hold": lambda: run(scenario, "own_hold")[0],
        "closed loop, own hold + monitor": lambda: run(scenario, "own_hold", monitor=True)[0],
    }
    best = {name: np.array([np.inf, np.inf]) for name in configurations}
    rounds = []  # each round's CPU ratios to that round's plant alone (run minutes apart at most)
    for _ in range(args.repeats):
        cpu = {}
        for name, measure in configurations.items():
            figures = measure()
            best[name] = np.minimum(best[name], figures)
            cpu[name] = figures[1]
        rounds.append({name: value / cpu["plant alone (baseline)"] for name, value in cpu.items()})
    baseline = best["plant alone (baseline)"]
    print(f"  {'configuration':44s} {'wall [s]':>8s} {'/ plant':>8s} {'CPU [s]':>8s} {'/ plant':>8s}")
    for name, (wall, cpu) in best.items():
        print(f"  {name:44s} {wall:8.3f} {wall / baseline[0]:8.2f} {cpu:8.3f} {cpu / baseline[1]:8.2f}")
    print("  (CPU: this process's time, the figure to trust on a loaded machine)")
    for label, python in (("compiled kernel", False), ("Python lean path", True)):
        per_call = min(controller_cost_us(scenario, python=python) for _ in range(args.repeats))
        print(
            f"  controller CalcWrench, {label}: {per_call:.1f} us CPU per call = "
            f"{per_call * 1e-6 * T * scenario.controller.rate_hz / baseline[1]:.2f} x the plant alone's "
            f"CPU time over {T:g} s"
        )
    with tempfile.TemporaryDirectory() as cache:
        starts = {
            "compiled": cold_start_s(cache),
            "from the cache": cold_start_s(cache),
            "no numba": cold_start_s(cache, numba=False),
        }
    print("  cold start of a fresh process: import, construction + numba's import, first calls [s]:")
    for label, (imported, built, first) in starts.items():
        print(f"    {label:15s} {imported:6.2f} {built:6.2f} {first:6.2f}")
    for name in ("closed loop, own hold", "closed loop, simulate()", "closed loop, simulate(), thrusters"):
        ratio = best[name][1] / baseline[1]
        per_round = [r[name] for r in rounds]
        median = float(np.median(per_round))
        print(
            f"  target <= 2.0 x the plant alone (CPU): {name}: best of each {ratio:.2f}, "
            f"{'met' if ratio <= 2.0 else 'NOT met'}; the median of the rounds' ratios {median:.2f} "
            f"(range {min(per_round):.2f}-{max(per_round):.2f} over {len(per_round)}), "
            f"{'met' if median <= 2.0 else 'NOT met'}"
        )

    steppers = {
        "plant alone (baseline)": lambda: configuration_stepper(scenario, "plant"),
        "floor: + actuation + C++ ZOH 1 kHz": lambda: configuration_stepper(scenario, "zoh"),
        "floor: + actuation + trivial Python 1 kHz": lambda: configuration_stepper(scenario, "python"),
        "floor: + thruster motors + C++ ZOH 1 kHz": lambda: configuration_stepper(thrusters, "zoh_thrusters"),
        "closed loop, simulate()": lambda: simulate_stepper(scenario),
        "closed loop, simulate(), thrusters": lambda: simulate_stepper(thrusters),
        "closed loop, own hold": lambda: configuration_stepper(scenario, "own_hold"),
    }
    per_sweep, per_chunk, plant_cpu = interleaved(steppers, T, period, chunk=args.chunk, sweeps=args.sweeps)
    print(
        f"interleaved: every configuration advanced in turn {args.chunk:g} s at a time, {args.sweeps} sweeps of "
        f"{T:g} s (CPU time / the plant alone's over the sweep; a slow spell hits all alike):"
    )
    plant_us = [cpu / (T * scenario.controller.rate_hz) * 1e6 for cpu in plant_cpu]
    print(
        f"  the plant alone: {', '.join(f'{us:.1f}' for us in plant_us)} us CPU per 1 ms sample "
        f"(whole runs above: {baseline[1] / (T * scenario.controller.rate_hz) * 1e6:.1f} us, the best)"
    )
    print(f"  {'configuration':44s} {'sweeps':>{7 * args.sweeps}s} {'median':>7s}  chunks' quartiles")
    medians = {}
    for name in per_chunk:
        values = [sweep[name] for sweep in per_sweep]
        medians[name] = float(np.median(values))
        q1, q3 = np.percentile(per_chunk[name], [25, 75])
        print(f"  {name:44s} {''.join(f'{v:7.2f}' for v in values)} {medians[name]:7.2f}  {q1:.2f}-{q3:.2f}")
    for name in ("closed loop, own hold", "closed loop, simulate()", "closed loop, simulate(), thrusters"):
        print(
            f"  target <= 2.0 x the plant alone (CPU, interleaved, the median of the sweeps): {name}: "
            f"{medians[name]:.2f}, {'met' if medians[name] <= 2.0 else 'NOT met'}"
        )

    print(f"max_step_size on the own-hold loop (period {period:g} s), state sampled every 10 ms:")
    equal = run(scenario, "own_hold", max_step_size=period, sample_period=0.01)
    hair = run(scenario, "own_hold", max_step_size=period * (1 + MAX_STEP_HAIR), sample_period=0.01)
    n = scenario.num_joints
    dq = np.abs(equal[2][:, :n] - hair[2][:, :n]).max()
    dv = np.abs(equal[2][:, n:] - hair[2][:, n:]).max()
    print(f"  = period:            {equal[1]:7d} steps, {equal[0][1]:.3f} s CPU")
    print(
        f"  = period (1 + {MAX_STEP_HAIR:g}): {hair[1]:7d} steps, {hair[0][1]:.3f} s CPU "
        f"({hair[1] / equal[1]:.2f} x the steps, {hair[0][1] / equal[0][1]:.2f} x the CPU time)"
    )
    print(f"  largest difference: {dq:.2e} rad, {dv:.2e} rad/s (integrator accuracy {scenario.simulator.accuracy:g})")
    print(f"machine load average after: {load_average()}")

    if args.profile:
        print(f"cProfile of one simulate() run, top {args.profile} by own time:")
        print(profile_simulate(scenario, args.profile))

    if args.no_estimated:
        return
    closed = best["closed loop, simulate()"]
    estimated = load_scenario(CASE_A_ESTIMATED)
    if args.duration is not None:
        estimated.duration = args.duration
    T_est = estimated.duration
    estimator_cost_us(estimated, calls=1, compiled=True)  # the EKF kernel's load, once per process
    print(f"machine load average before the estimated-state runs: {load_average()}")
    runs = {
        "closed loop, simulate() (EKF compiled)": lambda: run_estimated(estimated),
        "closed loop, simulate(), numpy EKF + diagram": lambda: run_estimated(estimated, numpy_ekf=True),
    }
    best_est = {name: np.array([np.inf, np.inf]) for name in runs}
    for _ in range(args.repeats):
        for name, measure in runs.items():
            best_est[name] = np.minimum(best_est[name], measure())
    print(f"case A on estimated state (IMUs + EKF at {estimated.controller.rate_hz:g} Hz), {T_est:g} s simulated:")
    print(f"  {'configuration':44s} {'wall [s]':>8s} {'x real':>8s} {'CPU [s]':>8s} {'x real':>8s} {'us/sample':>9s}")
    samples = T_est * estimated.controller.rate_hz
    for name, (wall, cpu) in best_est.items():
        print(f"  {name:44s} {wall:8.3f} {T_est / wall:8.2f} {cpu:8.3f} {T_est / cpu:8.2f} {cpu / samples * 1e6:9.1f}")
    wall_est, cpu_est = best_est["closed loop, simulate() (EKF compiled)"]
    print(
        f"  against the true-state loop (CPU, per sample): {cpu_est / samples * 1e6:.1f} vs "
        f"{closed[1] / (T * scenario.controller.rate_hz) * 1e6:.1f} us; the plant alone "
        f"{baseline[1] / (T * scenario.controller.rate_hz) * 1e6:.1f} us"
    )
    p = estimated.estimator.jacobian_period
    for label, compiled in (("compiled", True), ("numpy", False)):
        plain, refresh = min(estimator_cost_us(estimated, compiled=compiled) for _ in range(args.repeats))
        mean = ((p - 1) * plain + refresh) / p
        if compiled:
            compiled_plain = plain
        print(
            f"  EKF step alone, {label:8s}: {plain:7.1f} us, {refresh:.1f} us with the Jacobian refresh every "
            f"{p} steps ({'the chain model' if compiled else 'AutoDiffXd'}): {mean:.1f} us on average"
        )
    f_diagram, h_diagram, f_chain, h_chain, predict_chain = model_cost_us(estimated)
    print(
        f"  the estimator's model per call: f {f_diagram:.1f} us, h {h_diagram:.1f} us through the model "
        f"diagram (3 calls per sample); on the compiled chain model f {f_chain:.1f} us, h {h_chain:.1f} us, "
        f"and the prediction with its reading (Heun's step and h, one call per sample) {predict_chain:.1f} us"
    )
    floor = estimated_floor_us(load_scenario(CASE_A_ESTIMATED), 4.0, args.repeats)
    print("  the floor (CPU per sample at steady state, 4 s): the same loop fed back through a no-op")
    print("  estimator that evaluates the IMUs' readings and the wrench each sample and holds the true state:")
    for kind, us in floor.items():
        print(f"    {kind:22s} {us:7.1f} us per sample ({1e6 / us / 1e3:.2f} x real time)")
    budget = 200.0 - floor["IMUs with noise"]
    print(
        f"    5x real time is 200 us per sample: {budget:.0f} us left for the EKF's own work "
        f"(the EKF step alone above: {compiled_plain:.0f} us, on the compiled chain model)"
    )
    ratio = T_est / wall_est
    print(f"  target >= 5x real time (wall): {ratio:.2f}x, {'met' if ratio >= 5 else 'NOT met'}")
    print(f"machine load average after: {load_average()}")


if __name__ == "__main__":
    main()
