"""Simulating a scenario's closed loop and summarizing the run.

`simulate` is three named steps: `build_run` (the scenario's systems from the one builder, with
a logger per publish period beside them in one diagram, and its context), `advance` (Drake's
Simulator with the scenario's SimulatorConfig, watched at every controller sample and at the
end), and `collect` (the logs, realigned to the samples). A run ends in one of the `OUTCOMES`;
anything else that goes wrong (a programming error) is raised, never reported as a divergence.
"""

import copy
import dataclasses
import math
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink

from drake_pfl.builder import CONTROLLER, PLANT, AddSuspendedPlatform, ExportStationPorts, SetScenarioState
from drake_pfl.checks import Checker, divergence_reason
from drake_pfl.scenario import Scenario
from drake_pfl.studies.kpis import peak, response_time
from drake_pfl.systems import compiled
from drake_pfl.systems.pfl_controller import ControllerError
from drake_pfl.systems.thrusters import ThrustersConfig, electrical_energy, realized_wrench

OUTCOMES = {
    "completed": "ran to the end with a finite state within bounds",
    "diverged": "the state became non-finite, a joint speed exceeded divergence_velocity, or the plant reached "
    "a singular configuration of its joint chain",
    "controller_refused": "the PFL law could not act (an ill-conditioned model, a non-finite input)",
    "estimator_failed": "the state estimator's estimate became non-finite",
    "stalled": "the integrator stopped making progress (its step collapsed, or no simulated progress "
    "within the wall-clock budget), or it failed",
}
COVARIANCE_LOG_PERIOD = 0.01  # [s], rounded up to a whole number of controller periods (covariance_log_period)
# A stall: steps shorter than STALL_STEP_S for STALL_STEPS steps in a row, or less than one
# controller period of simulated time in STALL_WALL_S of wall time.
STALL_STEP_S = 1e-10
STALL_STEPS = 2000
STALL_WALL_S = 20.0
# A largest step equal to the controller period is raised by this relative hair (build_run).
MAX_STEP_HAIR = 1e-9


@dataclasses.dataclass
class Estimation:
    """The StateEstimator's record of a run with feedback: estimated | observed."""

    x_hat: np.ndarray  # (N, 2n) estimate x̂_{k|k} at the samples t
    P_t: np.ndarray  # (K,) times of the covariance samples (every 10 ms at 1 kHz: covariance_log_period)
    P: np.ndarray  # (K, 2n, 2n) covariance P_{k|k} at P_t
    skipped_samples: int  # sensor samples left out (missing or not finite)


@dataclasses.dataclass
class ThrusterRecord:
    """The thrusters' record of a run with actuation: thrusters, at the samples t."""

    config: ThrustersConfig
    t: np.ndarray  # (N,) [s]
    thrust: np.ndarray  # (N, count) [N] realized, after lag and limits
    thrust_command: np.ndarray  # (N, count) [N] the allocation's
    u_realized: np.ndarray  # (N, n_u) the wrench of the realized thrusts, frame C

    def summary(self, u: np.ndarray) -> dict:
        """thrust_peak_N per thruster; saturation_fraction: the share of samples in which the
        allocation commands some thruster at its upper limit (the lower limit is the allocation's
        idle, reached in every sample by design); allocation_error_max: the largest
        |u - u_realized| per component (from infeasibility and, with a time constant, the motor
        lag); energy_J and mean_power_W (electrical, momentum theory: docs/thrusters.md)."""
        at_max = (self.thrust_command >= self.config.max_thrust * (1 - 1e-9)).any(axis=1)
        m = min(len(u), len(self.u_realized))
        energy = electrical_energy(self.config, self.t, self.thrust) if len(self.t) > 1 else float("nan")
        duration = float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0
        finite = bool(np.isfinite(energy))
        return {
            "thrust_peak_N": _finite_or_none(np.max(self.thrust, axis=0)),
            "saturation_fraction": float(np.mean(at_max)),
            "allocation_error_max": _finite_or_none(_nanmax_abs(np.abs(u[:m] - self.u_realized[:m]))),
            "energy_J": float(energy) if finite else None,
            "mean_power_W": float(energy / duration) if finite and duration > 0 else None,
        }


@dataclasses.dataclass
class SimulationResult:
    scenario: Scenario
    t: np.ndarray  # (N,) [s]
    q: np.ndarray  # (N, n) [rad]
    v: np.ndarray  # (N, n) [rad/s]
    u: np.ndarray  # (N, n_u) commanded wrench [N, N, N m]; u[k] is the wrench of x[k]
    x_ref: np.ndarray  # (N, 2n)
    estimation: Estimation | None  # with an estimator in the diagram
    thrusters: "ThrusterRecord | None"  # with actuation: thrusters
    outcome: str  # one of OUTCOMES
    reason: str  # why the run stopped early, or ""
    sim_time_s: float
    wall_time_s: float
    name: str = ""  # the run's name in its figures' titles (plotting.run_title), or "" for the model's

    @property
    def completed(self) -> bool:
        return self.outcome == "completed"

    @property
    def diverged(self) -> bool:
        """True if the run did not complete (whatever the outcome); see `outcome`."""
        return not self.completed

    def summary(self) -> dict:
        """The figures of `summary.json` (NaN becomes null: "not settled" or "not available")."""
        mech = self.scenario.mechanism
        if len(self.t) == 0:
            raise RuntimeError("no samples logged")
        return {
            "scenario_model": self.scenario.model,
            "controller": self.scenario.controller.mode,
            "joints": list(mech.joints),
            "wrench_components": list(mech.wrench_components),
            "outcome": self.outcome,
            "diverged": self.outcome == "diverged",
            "reason": self.reason,
            "final_q": _finite_or_none(self.q[-1]),
            "final_v": _finite_or_none(self.v[-1]),
            "max_abs_u": _finite_or_none(_nanmax_abs(self.u)),
            "peak_q": _finite_or_none(peak(self.q)),
            "response_time_s": (
                [None] * len(mech.joints) if not self.completed else _finite_or_none(response_time(self.t, self.q))
            ),
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            **(self._estimation_summary() if self.estimation is not None else {}),
            **(self.thrusters.summary(self.u) if self.thrusters is not None else {}),
        }

    def estimation_error(self) -> np.ndarray:
        """x̂ - x at the samples, (N, 2n)."""
        return self.estimation.x_hat - np.hstack((self.q, self.v))

    def _estimation_summary(self) -> dict:
        n = self.scenario.num_joints
        e = self.estimation_error()
        finite = np.isfinite(e).all(axis=1)
        rms = np.sqrt(np.mean(e[finite] ** 2, axis=0)) if finite.any() else np.full(2 * n, np.nan)
        inside = self.estimator_consistency()
        return {
            "estimation_rms": {"q_rad": _finite_or_none(rms[:n]), "v_rad_per_s": _finite_or_none(rms[n:])},
            "estimator_consistency": {"q": _finite_or_none(inside[:n]), "v": _finite_or_none(inside[n:])},
            "skipped_samples": self.estimation.skipped_samples,
        }

    def estimator_consistency(self, band: float = 2.0) -> np.ndarray:
        """Per state (q then v), the fraction of the covariance samples (every 10 ms) at which the
        estimation error lies inside +-band sigma of the filter's own covariance (about 0.95 for a
        consistent filter at 2 sigma); NaN without samples."""
        e, est = self.estimation_error(), self.estimation
        if len(est.P_t) == 0 or len(self.t) == 0:
            return np.full(e.shape[1], np.nan)
        k = np.clip(np.searchsorted(self.t, est.P_t - 1e-9), 0, len(self.t) - 1)
        sigma = np.sqrt(np.maximum(np.diagonal(est.P, axis1=1, axis2=2), 0.0))
        ok = np.isfinite(e[k]).all(axis=1) & np.isfinite(sigma).all(axis=1)
        if not ok.any():
            return np.full(e.shape[1], np.nan)
        return np.mean(np.abs(e[k][ok]) <= band * sigma[ok], axis=0)


def _finite_or_none(a) -> list:
    return [float(x) if np.isfinite(x) else None for x in np.asarray(a, dtype=float)]


def _nanmax_abs(u) -> np.ndarray:
    a = np.abs(np.asarray(u, dtype=float))
    a[~np.isfinite(a)] = -np.inf
    out = a.max(axis=0) if len(a) else np.full(a.shape[1], np.nan)
    return np.where(np.isfinite(out), out, np.nan)


class EstimatorFailure(RuntimeError):
    """Raised by the run's watch when the estimate stops being finite."""


def covariance_log_period(rate_hz: float) -> float:
    """The estimator covariance's log period: COVARIANCE_LOG_PERIOD rounded up to a whole number
    of controller periods (0.01 s at 1 kHz and 100 Hz, 0.02 s at 50 Hz, 0.012 s at 250 Hz), so
    that each logged P is that of the sample just before it (and none is logged twice)."""
    period = 1.0 / rate_hz
    return period * max(1, math.ceil(COVARIANCE_LOG_PERIOD / period - 1e-9))


@dataclasses.dataclass(frozen=True)
class Logged:
    """Where a logged station output's samples are: the logger of its publish period (one for
    all the outputs logged at that period, through a Multiplexer) and its rows in that log."""

    logger: VectorLogSink
    rows: slice

    def samples(self, root_context) -> tuple[np.ndarray, np.ndarray]:
        """The sample times (K,) and the samples (K, size) logged so far."""
        log = self.logger.FindLog(root_context)
        return log.sample_times(), log.data()[self.rows].T


@dataclasses.dataclass
class Run:
    """A scenario's diagram with its loggers, simulator and context (from `build_run`)."""

    scenario: Scenario
    root: object  # the Diagram: the scenario's systems plus loggers
    station: object  # the diagram with the scenario's ports (MakeSuspendedPlatformDiagram's): `root` itself
    simulator: Simulator
    context: object
    logged: dict[str, Logged]  # {station output name: Logged}
    meshcat: object | None


def add_loggers(builder, outputs: dict, logged: dict) -> dict:
    """Logs the station's output ports `outputs` ({name: port}) named in `logged` ({name: publish
    period}): one logger per period, of the outputs of that period side by side (a Multiplexer),
    since each logger is a publish event the simulator visits at every step; {name: Logged}."""
    by_period = {}
    for name, period in logged.items():
        by_period.setdefault(period, []).append(name)
    found = {}
    for period, names in by_period.items():
        ports = [outputs[name] for name in names]
        if len(ports) == 1:
            logger = LogVectorOutput(ports[0], builder, publish_period=period)
            logger.set_name(f"{names[0]}_logger")
        else:
            mux = builder.AddNamedSystem(f"logged_every_{period:g}_s", Multiplexer([port.size() for port in ports]))
            for i, port in enumerate(ports):
                builder.Connect(port, mux.get_input_port(i))
            logger = LogVectorOutput(mux.get_output_port(), builder, publish_period=period)
            logger.set_name(f"logger_every_{period:g}_s")
        start = 0
        for name, port in zip(names, ports):
            found[name] = Logged(logger, slice(start, start + port.size()))
            start += port.size()
    return found


def build_run(scenario: Scenario, meshcat=None) -> Run:
    """The scenario's sampled closed loop, its logs (state, wrench and reference at the
    controller rate; the estimator's, when there is one) and a simulator ready to advance.
    The scenario is checked again (`Scenario.check`): a caller may have changed its fields since
    it was loaded, e.g. a controller rate that its IMUs' rates no longer divide."""
    scenario.check(Checker("the scenario given to build_run"))
    builder = DiagramBuilder()
    # The scenario's systems and the loggers in one flat diagram, which exports the scenario's
    # ports as MakeSuspendedPlatformDiagram's does (so it is the run's station too): the plant's
    # state one level less deep saves the integrator a lookup per element (docs/performance.md).
    ports = AddSuspendedPlatform(builder, scenario, meshcat)
    ExportStationPorts(builder, ports)
    period = 1.0 / scenario.controller.rate_hz
    logged = {"state": period, "wrench": period}
    if not scenario.reference_is_constant:
        logged["reference"] = period
    if scenario.feedback != "true_state":
        logged.update(estimate=period, estimator_covariance=covariance_log_period(scenario.controller.rate_hz))
    if scenario.actuation == "thrusters":
        logged.update(thrust=period, thrust_command=period)  # u_realized: computed from these after the run
    logged = add_loggers(builder, ports.outputs, logged)
    root = station = builder.Build()
    root.set_name(f"{scenario.model}_run")
    simulator = Simulator(root)
    config = scenario.simulator
    if abs(config.max_step_size * scenario.controller.rate_hz - 1.0) < 1e-12:
        # A largest step equal to the sample period makes the integrator take a ~1e-16 s sliver
        # step before each sample (rounding of the event times); a hair above it does not, and
        # changes the trajectory by ~1e-14 (docs/performance.md).
        config = copy.copy(config)
        config.max_step_size *= 1 + MAX_STEP_HAIR
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    from pydrake.common import RandomGenerator

    # Seeds every random source (sensor noise, turbulence) from the scenario's random_seed.
    root.SetRandomContext(context, RandomGenerator(scenario.random_seed))
    SetScenarioState(station, station.GetMyMutableContextFromRoot(context), scenario)
    return Run(scenario, root, station, simulator, context, logged, meshcat)


@dataclasses.dataclass
class Outcome:
    outcome: str
    reason: str
    wall_time_s: float


def _within_kernel(x, rows, v_max):  # pragma: no cover (compiled)
    """The watch's test of a sample, compiled: the plant's state x finite (its sum: a sum of finite
    states this large is a divergence too) and every joint speed x[rows] within +-v_max. The same
    decision as `advance`'s `within` in Python (a finite sum has finite terms), in one call that
    makes no Python objects."""
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i]
    if not math.isfinite(s):
        return False
    for i in rows:
        if x[i] > v_max or x[i] < -v_max:
            return False
    return True


_KERNELS: dict = {}


def _warm_up_within():
    x = np.zeros(10)
    x.setflags(write=False)  # as the plant's state view is
    return x, np.arange(5, 10), 1.0


def compiled_within():
    """`_within_kernel` compiled by numba (cached on disk), or None (see compiled.py)."""
    return compiled.compiled(
        _KERNELS, "within", _within_kernel, _warm_up_within, what="the watch's compiled state test", fallback="Python"
    )


def _plant_state_view(run: Run) -> tuple[np.ndarray, list[int]]:
    """A read-only view of the simulated plant's continuous state (q, v) in the run's context,
    which the integrator updates in place (so reading it costs no port evaluation), and the
    rows in it of the mechanism's joint speeds, by joint name (the station's `state` output is
    those joints' (q, v); the crane's plant has its trolley's too)."""
    plant = run.station.GetSubsystemByName(PLANT)
    x = plant.GetMyContextFromRoot(run.context).get_continuous_state_vector().get_value()
    if x.size != plant.num_multibody_states():
        raise RuntimeError(f"the plant has {x.size} continuous states, not its (q, v): is it discrete?")
    nq = plant.num_positions()
    return x, [nq + plant.GetJointByName(name).velocity_start() for name in run.scenario.mechanism.joints]


def _the_only_state_update(diagram, controller) -> bool:
    """True if `controller` is the one system of `diagram` (nested diagrams too) with a discrete
    or abstract state, i.e. the only one whose events change a state at the samples."""
    for system in diagram.GetSystems():
        if system is controller:
            continue
        if hasattr(system, "GetSystems"):
            if not _the_only_state_update(system, controller):
                return False
        elif system.num_discrete_state_groups() > 0 or system.num_abstract_states() > 0:
            return False
    return True


def take_up_kernels(run: Run, t_final: float) -> list[str]:
    """Takes up now the compiled kernels of the run's systems whose countdowns would run out
    within the stretch from the run's time to t_final (`compiled.use_compiled_kernels`, counting
    one call per controller sample: the exact drag's countdown, three calls per step, runs out
    sooner), so that such a stretch runs them from its first sample instead of after
    COMPILE_AFTER_CALLS samples on the Python paths. A shorter stretch leaves them to their
    countdowns (a run shorter than its countdowns never imports numba). The names of the run's
    systems that run their compiled kernels, taken up now or before."""
    samples = (t_final - run.context.get_time()) * run.scenario.controller.rate_hz
    return compiled.use_compiled_kernels(run.root, math.floor(max(samples, 0.0) + 1e-6))


def advance(run: Run, t_final: float) -> Outcome:
    """Advances `run` to t_final, watching it: the state at every controller sample and at the
    end (`checks.divergence_reason`), and the integrator's progress at every step. A long
    stretch takes the kernels up at its start (`take_up_kernels`); while the run's systems run
    compiled kernels (numba loaded anyway), the watch tests each sample with its compiled test
    too (`compiled_within`). Where the sampled controller is fed the plant's whole true state it
    tests each sample itself, in the update that reads that state anyway, and ends the run there
    (`builder.SampleWatch`); the watch then leaves the samples to it and reports the same reason."""
    scenario, simulator, context = run.scenario, run.simulator, run.context
    state_port = run.station.GetOutputPort("state")
    station_context = run.station.GetMyContextFromRoot(context)
    estimate_port = run.station.GetOutputPort("estimate") if "estimate" in run.logged else None
    n, v_max = scenario.num_joints, float(scenario.divergence_velocity)  # a float: the compiled test's type
    period = 1.0 / scenario.controller.rate_hz
    watch = {"outcome": "completed", "reason": ""}
    # The watch's running figures live in closure cells: the monitor runs at every step.
    next_sample, t_last, short_steps, sample_wall = 0.0, 0.0, 0, time.perf_counter()
    succeeded = EventStatus.Succeeded()

    def stop(outcome, reason):
        watch["outcome"], watch["reason"] = outcome, reason
        return EventStatus.ReachedTermination(run.root, reason)

    # The sampled controller tests each sample's state itself when it is fed the plant's whole
    # true state (`builder.SampleWatch`: its update reads that state anyway), ending the run there;
    # the watch then leaves the steps that end at a sample time to it (its own are on the same
    # grid: k * period) and keeps every other step. Only where the controller is the one system
    # that updates a state at the samples: then nothing else runs between the watch's old test
    # and the controller's, so they decide alike (an update of another system, a sampled drag's
    # hold say, would run on the sample's state before the controller ended the run).
    controller = run.station.GetSubsystemByName(CONTROLLER) if run.station.HasSubsystemNamed(CONTROLLER) else None
    samples_tested = (
        controller is not None
        and controller.divergence_velocity() == v_max
        and _the_only_state_update(run.root, controller)
    )
    rate = float(scenario.controller.rate_hz)
    x_view, speed_rows = _plant_state_view(run)
    rows = np.array(speed_rows, dtype=np.int64)
    lo, hi = speed_rows[0], speed_rows[-1] + 1
    contiguous = speed_rows == list(range(lo, hi))  # the speeds as one slice of the state (the common case)
    perf_counter, isfinite, sample_step = time.perf_counter, math.isfinite, 0.999 * period

    def within(values):
        """True if the plant's state `values` (a list) is finite with every joint speed within
        +-v_max: the watch's one test of a sample (in few operations: it runs at every step)."""
        speeds = values[lo:hi] if contiguous else [values[i] for i in speed_rows]
        return isfinite(sum(values)) and max(speeds) <= v_max and min(speeds) >= -v_max

    def diverged(t):
        """The state at t as a divergence: its reason, or "" (read from the plant's own state,
        with no port evaluation)."""
        if within(x_view.tolist()):
            return ""
        reason = divergence_reason(state_port.Eval(station_context), t, v_max, n)
        return reason or f"the plant's state is not finite at t = {t:.4f} s"

    def monitor(root_context):
        nonlocal next_sample, t_last, short_steps, sample_wall
        t = root_context.get_time()
        step = t - t_last
        t_last = t
        if step >= STALL_STEP_S and t >= next_sample:
            # The common case, a step that reaches a sample, in few operations (the monitor runs
            # at every step): the same decisions as the general path below.
            short_steps = 0
            next_sample = t + sample_step
            sample_wall = perf_counter()
            if samples_tested and t == round(t * rate) * period:  # a sample time, as Drake computes it
                return succeeded
            if within_kernel(x_view, rows, v_max) if within_kernel is not None else within(x_view.tolist()):
                return succeeded
            reason = diverged(t)  # the Python test decides (the compiled one agrees with it: tested)
            return stop("diverged", reason) if reason else succeeded
        if step < STALL_STEP_S and t > 0:
            short_steps += 1
            if short_steps >= STALL_STEPS:
                return stop(
                    "stalled",
                    f"integrator stalled at t = {t:.6g} s: {STALL_STEPS} steps in a row "
                    f"shorter than {STALL_STEP_S:g} s",
                )
        else:
            short_steps = 0
        if t < next_sample:
            if 0 < step < 0.1 * period:  # the integrator is shrinking its steps: watch each one
                reason = diverged(t)
                if reason:
                    return stop("diverged", reason)
            if perf_counter() - sample_wall > STALL_WALL_S:
                return stop(
                    "stalled",
                    f"integrator stalled at t = {t:.6g} s: less than one controller period "
                    f"of simulated time in {STALL_WALL_S:g} s of wall time",
                )
            return succeeded
        next_sample = t + sample_step
        sample_wall = perf_counter()
        reason = diverged(t)
        if reason:
            return stop("diverged", reason)
        return succeeded

    simulator.set_monitor(monitor)
    meshcat = run.meshcat
    if meshcat is not None:
        meshcat.DeleteRecording()  # a recording of this run only
        meshcat.StartRecording(frames_per_second=64.0)
    wall_start = time.perf_counter()
    # A long stretch runs the kernels from its first sample, and the watch's test then compiled
    # too (numba is loaded anyway; the monitor reads within_kernel when it runs).
    within_kernel = compiled_within() if take_up_kernels(run, t_final) else None
    status = None
    try:
        simulator.Initialize()
        if watch["outcome"] == "completed":
            status = simulator.AdvanceTo(t_final)
    except ControllerError as e:
        stop("controller_refused", f"stopped at t = {context.get_time():.4f} s: {e}")
    except EstimatorFailure as e:
        stop("estimator_failed", f"stopped at t = {context.get_time():.4f} s: {e}")
    except RuntimeError as e:
        text = " ".join(str(e).split())
        if "not positive-definite" in text:  # the plant's articulated inertia at a singular joint chain
            stop(
                "diverged",
                f"the plant reached a singular configuration at t = {context.get_time():.4f} s "
                f"(e.g. q2 = +-pi/2, where the swing joints of cable 1 align): {text}",
            )
        elif "Detected NaN in applied" in text:  # a force from a state gone non-finite mid-step
            stop("diverged", f"the state is not finite inside the step at t = {context.get_time():.4f} s: {text}")
        elif text.startswith("StateEstimator"):
            stop("estimator_failed", f"stopped at t = {context.get_time():.4f} s: {text}")
        elif _is_integrator_failure(text):
            stop("stalled", f"the integrator failed at t = {context.get_time():.4f} s: {text}")
        else:
            raise
    if (
        status is not None
        and watch["outcome"] == "completed"
        and status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition
    ):
        # Ended by a system, not the watch: only the controller's test of a sample may (its
        # reason again by the one rule, from the plant's state).
        t = context.get_time()
        reason = divergence_reason(state_port.Eval(station_context), t, v_max, n)
        if status.system() is not controller or not reason:
            raise RuntimeError(
                f"the run was ended at t = {t:.4f} s by {status.FormatMessage()!r}, which is no divergence by "
                f"divergence_velocity = {v_max:g} rad/s (was the scenario changed after build_run?)"
            )
        stop("diverged", reason)
    wall = time.perf_counter() - wall_start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    if watch["outcome"] == "completed":
        simulator.AdvancePendingEvents()  # the updates of the last sample time
        t = context.get_time()
        reason = divergence_reason(state_port.Eval(station_context), t, v_max, n)
        if reason:
            stop("diverged", reason)
        elif estimate_port is not None and not np.isfinite(estimate_port.Eval(station_context)).all():
            stop("estimator_failed", f"the estimate is not finite at t = {t:.4f} s")
    return Outcome(watch["outcome"], watch["reason"], wall)


def _is_integrator_failure(text: str) -> bool:
    """Drake's integrators' own failures (step-size collapse, error control, Newton)."""
    markers = ("step size", "Error control", "error control", "integrator", "Integrator", "converge", "minimum step")
    return any(m in text for m in markers)


def collect(run: Run, outcome: Outcome) -> SimulationResult:
    """The logged samples, realigned: the wrench is held (the controller's own hold), so its
    logger sees at t_k the wrench held since t_k-1 (publish events come before the discrete update
    of the same instant), so its log is shifted by one sample and the last sample's wrench is read
    from the diagram after the final update. The estimator's stored estimate and the thrusters' held
    command are realigned the same way. A run stopped early may lack the
    last samples of some logs, or every sample (then the state it stopped in is the one sample,
    with no wrench: NaN)."""
    scenario, context, station = run.scenario, run.context, run.station
    station_context = station.GetMyContextFromRoot(context)
    completed = outcome.outcome == "completed"
    n = scenario.num_joints

    def log(name):
        """The times and samples of `name`'s log."""
        return run.logged[name].samples(context)

    def held(name):
        """A log of a held value (sample k is logged at t_k+1), realigned to samples."""
        data = log(name)[1][1:]
        if completed:
            data = np.vstack((data, station.GetOutputPort(name).Eval(station_context)))
        return data

    t, x = log("state")
    u = held("wrench")
    has_estimator = "estimate" in run.logged
    if has_estimator:
        x_hat = held("estimate")
        P_t, P = log("estimator_covariance")
        P_t = P_t[1:] - 1.0 / scenario.controller.rate_hz
        P = P[1:].reshape(-1, 2 * n, 2 * n)
        skipped = int(station.GetOutputPort("skipped_samples").Eval(station_context)[0])
    lengths = [len(t), len(u)] + ([len(x_hat)] if has_estimator else [])
    if "thrust" in run.logged:
        thrust_command = held("thrust_command")
        # Without a motor lag the thrust is the held command, limited: logged a sample late too.
        thrust = log("thrust")[1] if scenario.thrusters.has_motor_lag() else held("thrust")
        lengths += [len(thrust_command), len(thrust)]
    m = min(lengths)
    t, x, u = t[:m], x[:m], u[:m]
    if "reference" in run.logged:
        x_ref = log("reference")[1][:m]
    else:
        x_ref = np.tile(scenario.x_ref(), (m, 1))
    if m == 0:
        # Stopped before the first sample was logged: its initial state is the one sample (the
        # context may hold an integrator's rejected trial state).
        t = np.array([0.0])
        x = np.concatenate((scenario.q0(), scenario.v0()))[None, :]
        u = np.full((1, scenario.mechanism.num_outputs), np.nan)
        x_ref = scenario.x_ref()[None, :]
        if has_estimator:
            x_hat = np.full((1, 2 * n), np.nan)
    estimation = Estimation(x_hat=x_hat[: len(t)], P_t=P_t, P=P, skipped_samples=skipped) if has_estimator else None
    thrusters = None
    if "thrust" in run.logged:
        k = len(t)
        if m == 0:  # nothing logged: the one sample has no thrusts either
            thrust = thrust_command = np.full((1, scenario.thrusters.count), np.nan)
        thrust, thrust_command = thrust[:k], thrust_command[:k]
        thrusters = ThrusterRecord(
            config=scenario.thrusters,
            t=t,
            thrust=thrust,
            thrust_command=thrust_command,
            u_realized=realized_wrench(scenario.thrusters, scenario.model, x[:k, :n], thrust),
        )
    return SimulationResult(
        scenario=scenario,
        t=t,
        q=x[:, :n],
        v=x[:, n:],
        u=u,
        x_ref=x_ref,
        estimation=estimation,
        thrusters=thrusters,
        outcome=outcome.outcome,
        reason=outcome.reason,
        sim_time_s=float(context.get_time()),
        wall_time_s=outcome.wall_time_s,
    )


def simulate(*, scenario: Scenario, meshcat=None, t_final: float | None = None) -> SimulationResult:
    """Runs the sampled closed loop of `scenario` for `t_final` (default: its duration) and
    returns its samples and outcome (see OUTCOMES)."""
    t_final = scenario.duration if t_final is None else t_final
    if not (math.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be a positive finite time, got {t_final}")
    run = build_run(scenario, meshcat)
    return collect(run, advance(run, t_final))
