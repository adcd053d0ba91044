"""Scenarios: one typed dataclass, loaded from YAML with Drake's `yaml_load_typed`.

A scenario file states only what differs from the defaults below; the defaults are the
paper's simulation setup (docs/conventions.md). Shipped scenarios (the repository's
diagrams/ folder, package data `drake_pfl.scenarios`) can be named (`case_a`) as well as given
by path. Bad files fail with `ScenarioError` (= `drake_pfl.checks.ConfigError`), one line naming
the file and the field; each config checks its own fields (`check` beside its dataclass).
"""

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from drake_pfl.checks import Checker, ConfigError, ScenarioError, load_config
from drake_pfl.model import MECHANISMS, PlantParameters, get_mechanism, package_data_dir
from drake_pfl.systems.crane import PLUMB_JOINTS, CraneConfig, InputShaping, TrolleyMove
from drake_pfl.systems.pfl_controller import PflControllerParams
from drake_pfl.systems.sensors import SensorsConfig, measurement_channels
from drake_pfl.systems.state_estimator import EstimatorConfig
from drake_pfl.systems.thrusters import ThrustersConfig
from drake_pfl.systems.wind import WindConfig

__all__ = ["Scenario", "ScenarioError", "ConfigError", "load_scenario", "validate_scenario"]

FEEDBACK_MODES = ("true_state", "estimated", "observed")
# How the platform makes the wrench: exactly (ideal) or with its thrusters (allocation, motor lag,
# limits, rotor torques: docs/thrusters.md).
ACTUATION_MODES = ("ideal", "thrusters", "none")

# Bounds on what no physical run of this machine needs (one line now, not hours later).
MAX_DURATION_S = 1e5
MAX_SEED = 2**32 - 1  # Drake's RandomGenerator and numpy take 32-bit seeds


@dataclasses.dataclass(kw_only=True)
class SinusoidalReference:
    """q_ref(t) = reference.q + amplitude sin(2 pi frequency_hz t + phase), with its
    derivative as v_ref (paper Fig. 5: tracking a sinusoidal reference)."""

    amplitude: list[float] = dataclasses.field(default_factory=list)  # per joint [rad]
    frequency_hz: float = 0.0  # must be set (positive)
    phase: list[float] | None = None  # per joint [rad]; unset: zeros

    def check(self, c: Checker, *, num_joints: int, model: str) -> None:
        c.vector("amplitude", self.amplitude, num_joints, what=model)
        c.vector("phase", self.phase, num_joints, what=model)
        c.positive("frequency_hz", self.frequency_hz, high=100.0, unit=" Hz")


@dataclasses.dataclass(kw_only=True)
class JointState:
    """Joint positions q [rad] and velocities v [rad/s]; unset means zeros."""

    q: list[float] | None = None
    v: list[float] | None = None

    def check(self, c: Checker, *, num_joints: int, model: str) -> None:
        c.vector("q", self.q, num_joints, low=-100.0, high=100.0, what=model)
        c.vector("v", self.v, num_joints, low=-1e3, high=1e3, what=model)


def _default_simulator_config() -> SimulatorConfig:
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=1e-3,
        accuracy=1e-5,
        use_error_control=True,
    )


# CENIC looks for a MultibodyPlant named "plant" at the top of the simulated diagram; here the
# plant sits inside the scenario's diagram, with the loggers around it.
UNSUPPORTED_SCHEMES = ("cenic",)


def check_simulator_config(s: SimulatorConfig, c: Checker) -> None:
    """The rules of Drake's SimulatorConfig (a Drake struct: its check lives here)."""
    c.choice(
        "integration_scheme", s.integration_scheme, [x for x in GetIntegrationSchemes() if x not in UNSUPPORTED_SCHEMES]
    )
    c.number("max_step_size", s.max_step_size, low=1e-7, high=1.0, unit=" s")
    c.number("accuracy", s.accuracy, low=1e-12, high=1.0)
    c.nonnegative("target_realtime_rate", s.target_realtime_rate, high=1e3)
    c.require("start_time", s.start_time == 0, f"must be 0, got {s.start_time}")


@dataclasses.dataclass(kw_only=True)
class Scenario:
    # Which mechanism: suspended_platform (5-DOF) or planar_double_pendulum (2-DOF).
    model: str = "suspended_platform"
    # The simulated (true) plant's masses and inertias; the controller keeps the nominal
    # model of the URDF.
    plant: PlantParameters = dataclasses.field(default_factory=PlantParameters)
    controller: PflControllerParams = dataclasses.field(default_factory=PflControllerParams)
    # ideal: u applied exactly, at any size; thrusters: by the `thrusters` below; none: the
    # platform's rotors are off (the controller still computes u, nothing applies it).
    actuation: str = "ideal"
    thrusters: ThrustersConfig = dataclasses.field(default_factory=ThrustersConfig)
    # What the controller acts on: true_state (the plant's), estimated (the
    # StateEstimator's estimate from the simulated IMUs), or observed (the true state,
    # with the estimator running alongside to be studied).
    feedback: str = "true_state"
    sensors: SensorsConfig = dataclasses.field(default_factory=SensorsConfig)
    estimator: EstimatorConfig = dataclasses.field(default_factory=EstimatorConfig)
    # Wind on the platform and the load through quadratic drag (calm by default).
    wind: WindConfig = dataclasses.field(default_factory=WindConfig)
    # A crane: the suspension point on a trolley moving in x and y of the world (docs/crane.md),
    # driven along `trolley_move`, its command optionally shaped; unset: a fixed suspension point.
    crane: CraneConfig | None = None
    trolley_move: TrolleyMove | None = None
    shaping: InputShaping = dataclasses.field(default_factory=InputShaping)
    initial_state: JointState = dataclasses.field(default_factory=JointState)
    # The set point (q_ref, v_ref) fed to the controller's reference input, and an
    # optional sinusoid added to it (then fed by a TrajectorySource).
    reference: JointState = dataclasses.field(default_factory=JointState)
    reference_trajectory: SinusoidalReference | None = None
    duration: float = 30.0  # [s]
    simulator: SimulatorConfig = dataclasses.field(default_factory=_default_simulator_config)
    random_seed: int = 0
    # A run whose joint speed exceeds this [rad/s], or whose state is not finite, is
    # stopped and reported as diverged.
    divergence_velocity: float = 50.0

    @property
    def mechanism(self):
        return get_mechanism(self.model)

    def with_controller_mode(self, mode: str) -> "Scenario":
        """A copy of this scenario with controller.mode = mode."""
        return dataclasses.replace(self, controller=dataclasses.replace(self.controller, mode=mode))

    def q0(self) -> np.ndarray:
        return _or_zeros(self.initial_state.q, self.num_joints)

    def v0(self) -> np.ndarray:
        return _or_zeros(self.initial_state.v, self.num_joints)

    def reference_at(self, t: np.ndarray) -> np.ndarray:
        """(q_ref, v_ref) at the times t, (len(t), 2n)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        x = np.tile(self.x_ref(), (len(t), 1))
        traj = self.reference_trajectory
        if traj is not None:
            n = self.num_joints
            w = 2 * np.pi * traj.frequency_hz
            A = np.asarray(traj.amplitude, dtype=float)
            phase = _or_zeros(traj.phase, n)
            x[:, :n] += A * np.sin(w * t + phase)
            x[:, n:] += A * w * np.cos(w * t + phase)
        return x

    @property
    def reference_is_constant(self) -> bool:
        """Whether the controller's reference is the constant set point `x_ref()`: not with a
        sinusoid added, nor with a crane's plumb set point (docs/crane.md section 7.1)."""
        moving_crane = self.crane is not None and self.crane.holds_plumb(self.actuation)
        return self.reference_trajectory is None and not moving_crane

    @property
    def feeds_base_acceleration(self) -> bool:
        """Whether the controller is fed the crane's commanded trolley acceleration (its
        `base_acceleration_W` input: crane.feed_forward, docs/crane.md)."""
        return self.crane is not None and self.crane.feed_forward

    def x_ref(self) -> np.ndarray:
        n = self.num_joints
        return np.concatenate((_or_zeros(self.reference.q, n), _or_zeros(self.reference.v, n)))

    @property
    def num_joints(self) -> int:
        return len(self.mechanism.joints)

    def check(self, c: Checker) -> None:
        """Raises ConfigError naming the first bad field."""
        c.choice("model", self.model, sorted(MECHANISMS))
        mech = self.mechanism
        n, model = len(mech.joints), self.model
        self.plant.check(c.at("plant"))
        self.controller.check(c.at("controller"), mechanism=mech)
        c.choice("actuation", self.actuation, ACTUATION_MODES)
        if self.actuation == "thrusters":
            self.thrusters.check(c.at("thrusters"))
        c.choice("feedback", self.feedback, FEEDBACK_MODES)
        needs_estimator = self.feedback != "true_state"
        self.sensors.check(c.at("sensors"), controller_rate_hz=self.controller.rate_hz, needs_estimator=needs_estimator)
        self.estimator.check(
            c.at("estimator"), num_joints=n, num_measurements=3 * len(measurement_channels(self.sensors))
        )
        self.wind.check(c.at("wind"))
        if self.crane is not None:
            self.crane.check(c.at("crane"))
            c.require("trolley_move", self.trolley_move is not None, "is required with a crane")
            self.trolley_move.check(c.at("trolley_move"), self.crane)
            self.shaping.check(c.at("shaping"))
            c.require("model", self.model == "suspended_platform", "must be suspended_platform with a crane")
            c.require(
                "shaping.modes",
                self.shaping.modes != "closed_loop" or self.shaping.kind == "none" or self.actuation != "none",
                "is closed_loop, which needs the platform on (actuation: ideal or thrusters)",
            )
            if self.crane.holds_plumb(self.actuation):
                # The plumb set point replaces q1, q2, q4, q5 of the scenario's (docs/crane.md section 7).
                q_ref = _or_zeros(self.reference.q, n)
                moved = [j for j, value in zip(mech.joints, q_ref) if value != 0.0 and j in PLUMB_JOINTS]
                c.require(
                    "reference.q",
                    not moved,
                    f"must be zero on {', '.join(PLUMB_JOINTS)} with crane.hold_plumb (the set point follows the "
                    f"plumb equilibrium there); nonzero on {', '.join(moved)}; or set crane.hold_plumb: false",
                )
                c.require(
                    "reference_trajectory",
                    self.reference_trajectory is None,
                    "must be unset with crane.hold_plumb (or set crane.hold_plumb: false)",
                )
            c.require(
                "feedback",
                self.feedback == "true_state",
                "must be true_state with a crane (the estimator's model has a fixed suspension point)",
            )
        else:
            c.require("trolley_move", self.trolley_move is None, "needs a crane (set the crane field)")
        self.initial_state.check(c.at("initial_state"), num_joints=n, model=model)
        self.reference.check(c.at("reference"), num_joints=n, model=model)
        c.require(
            "reference.v",
            self.reference.v is None or not any(self.reference.v),
            "must be zero: the reference is a constant set point",
        )
        if self.reference_trajectory is not None:
            self.reference_trajectory.check(c.at("reference_trajectory"), num_joints=n, model=model)
        c.positive("duration", self.duration, high=MAX_DURATION_S, unit=" s")
        check_simulator_config(self.simulator, c.at("simulator"))
        c.integer("random_seed", self.random_seed, low=0, high=MAX_SEED)
        c.positive("divergence_velocity", self.divergence_velocity, high=1e4, unit=" rad/s")


def _or_zeros(values, n):
    return np.zeros(n) if values is None else np.asarray(values, dtype=float)


def shipped_scenarios_dir() -> Path:
    """The folder of the shipped scenario files (diagrams/ in a source checkout)."""
    return package_data_dir("scenarios", "diagrams")


def shipped_scenarios() -> list[str]:
    """Names of the shipped scenario files (without .yaml), campaigns excluded."""
    return sorted(p.stem for p in shipped_scenarios_dir().glob("*.yaml") if not p.stem.startswith("campaign_"))


def resolve_scenario_path(name_or_path) -> Path:
    """A path as given if it exists; else a shipped scenario by name (`case_a` or
    `case_a.yaml`)."""
    path = Path(name_or_path)
    if path.exists() or path.parent != Path("."):
        return path
    shipped = shipped_scenarios_dir() / (path.name if path.suffix == ".yaml" else f"{path.name}.yaml")
    if shipped.is_file():
        return shipped
    raise ScenarioError(
        f"scenario {name_or_path} is neither a file nor a shipped scenario; shipped: {', '.join(shipped_scenarios())}"
    )


def load_scenario(path, *, controller: str | None = None) -> Scenario:
    """Loads and checks a scenario file (a path or a shipped scenario's name);
    `controller` overrides controller.mode."""
    path = resolve_scenario_path(path)
    scenario = load_config(path, Scenario, what="scenario")
    if controller is not None:
        scenario.controller.mode = controller
    validate_scenario(scenario, source=str(path))
    return scenario


def validate_scenario(scenario: Scenario, *, source: str = "scenario") -> None:
    """Raises ScenarioError naming the first bad field of `scenario`."""
    scenario.check(Checker(source))
