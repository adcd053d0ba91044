"""The crane: a trolley that carries the suspension point, its drive, input shaping of its
command, and the feed-forward of its acceleration (docs/crane.md).

- `urdf/suspended_platform_crane.urdf` is the 5-DOF chain of `urdf/suspended_platform.urdf` on
  two actuated prismatic joints `trolley_x`, `trolley_y` (world x, then world y);
  `add_crane_mechanism` loads it (package://drake_pfl/suspended_platform_crane.urdf).
- `CraneConfig` (the drive and its limits), `TrolleyMove` (point to point, or through waypoints,
  rest to rest with trapezoidal speed) and `InputShaping` (ZV / ZVD, for the first swing mode
  or both) are typed configs with `check` methods.
- `swing_modes` linearizes the passive suspended chain (Drake's `Linearize`, the suspension
  point held still) about rest; `design_shaper` makes ZV/ZVD impulse sequences for those modes.
- `MakeTrolleyCommand` is the (shaped) trolley position as a piecewise polynomial: position,
  speed and acceleration, exact (piecewise quadratic).
- `AddCraneDrive` adds the command (`TrajectorySource`), a PD drive with acceleration
  feed-forward (`PidController`, `MatrixGain`, `Adder`), the force limit (`Saturation`) and
  connects them to the plant's actuation input, all Drake primitives.
- `AddJointStateSelector` picks (q, v) of named joints out of a plant's state (a `MatrixGain`),
  e.g. q1..q5 for the unchanged 5-DOF PFL controller.
- `base_acceleration_generalized_forces` is the generalized force tau_a = -m J_com^T a_B of a
  translating suspension point's acceleration on the fixed 5-DOF model.
"""

import dataclasses
import math

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder, InputPortSelection, OutputPort, OutputPortSelection
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
    Linearize,
    MatrixGain,
    Saturation,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from drake_pfl.checks import Checker
from drake_pfl.model import LOAD_BODY, MODELS_PACKAGE, add_mechanism, get_mechanism, models_package_xml

CRANE_URDF = "suspended_platform_crane.urdf"
CRANE_URL = f"package://{MODELS_PACKAGE}/{CRANE_URDF}"
TROLLEY_JOINTS = ("trolley_x", "trolley_y")  # world x, world y
TROLLEY_BODY = "trolley"
SUSPENSION_BODY = "crane"  # the suspension point (origin of its body frame)
SUSPENDED_JOINTS = get_mechanism("suspended_platform").joints  # q1..q5
SHAPING_KINDS = ("none", "zv", "zvd", "zv_two_modes", "zvd_two_modes")
# Which swing modes a shaper is designed for: the passive chain's (`swing_modes`) or the
# closed loop's with the scenario's controller (the builder's `CraneClosedLoopPoles`).
SHAPING_MODES = ("passive", "closed_loop")
# The kinds a closed-loop design takes: the closed loop has one swing mode per plane (and on the
# thrusters motor modes above it), not the passive chain's two.
CLOSED_LOOP_SHAPING_KINDS = ("none", "zv", "zvd")

# Bounds no construction-site crane trolley drive leaves.
MAX_TROLLEY_MASS_KG = 1e5
MAX_BANDWIDTH_HZ = 50.0
MAX_SPEED_M_S = 20.0
MAX_ACCELERATION_M_S2 = 20.0
MAX_FORCE_N = 1e7
MAX_RAIL_HALF_LENGTH_M = 1e3
MAX_PLUMB_BLEND_TIME_S = 60.0


def add_crane_mechanism(plant: MultibodyPlant):
    """Adds the crane URDF to a plant not yet finalized; returns its model instance."""
    parser = Parser(plant)
    if not parser.package_map().Contains(MODELS_PACKAGE):
        parser.package_map().AddPackageXml(str(models_package_xml()))
    (instance,) = parser.AddModelsFromUrl(CRANE_URL)
    return instance


def make_crane_plant() -> MultibodyPlant:
    """A finalized continuous-time plant of the crane model with its nominal parameters."""
    plant = MultibodyPlant(time_step=0.0)
    add_crane_mechanism(plant)
    plant.Finalize()
    return plant


# Configs.


@dataclasses.dataclass(kw_only=True)
class CraneConfig:
    """The trolley drive: a position loop of the given bandwidth with acceleration feed-forward,
    its force limited; the speed and acceleration limits of the trolley's moves; the rails."""

    trolley_mass: float | None = None  # [kg]; None: the URDF's 300 kg
    bandwidth_hz: float = 2.0  # natural frequency of the position loop [Hz]
    damping_ratio: float = 1.0  # of the position loop
    max_speed: float = 1.0  # [m/s] (60 m/min, a tower crane's fast trolley speed)
    max_acceleration: float = 1.0  # [m/s^2]
    max_force: float = 2000.0  # [N] per axis
    rail_half_length_x: float = 10.0  # [m]: trolley_x within +-this
    rail_half_length_y: float = 10.0  # [m]: trolley_y within +-this
    # The controller's knowledge of the crane: true feeds the trolley's commanded acceleration
    # forward into the PFL law (docs/crane.md); false leaves it an unknown disturbance.
    feed_forward: bool = True
    # With feed_forward, the set point of q1, q2, q4, q5 follows the equilibrium that holds the
    # load plumb below the trolley under the commanded acceleration (`plumb_equilibrium`);
    # false keeps the scenario's fixed set point. Without feed_forward the controller knows no
    # acceleration, and the plumb equilibrium of none is the fixed set point q = 0.
    hold_plumb: bool = True
    # [s] the window over which the plumb set point averages the commanded acceleration
    # (`plumb_reference`): its steps become ramps this long.
    plumb_blend_time: float = 0.25

    def check(self, c: Checker, *, travelling_mass: float | None = None) -> None:
        """`travelling_mass`: everything the drive accelerates [kg] (trolley and the suspended
        chain), when known; the force limit must accelerate it at max_acceleration."""
        if self.trolley_mass is not None:
            c.positive("trolley_mass", self.trolley_mass, high=MAX_TROLLEY_MASS_KG, unit=" kg")
        c.positive("bandwidth_hz", self.bandwidth_hz, high=MAX_BANDWIDTH_HZ, unit=" Hz")
        c.positive("damping_ratio", self.damping_ratio, high=10.0)
        c.positive("max_speed", self.max_speed, high=MAX_SPEED_M_S, unit=" m/s")
        c.positive("max_acceleration", self.max_acceleration, high=MAX_ACCELERATION_M_S2, unit=" m/s^2")
        c.positive("max_force", self.max_force, high=MAX_FORCE_N, unit=" N")
        c.positive("rail_half_length_x", self.rail_half_length_x, high=MAX_RAIL_HALF_LENGTH_M, unit=" m")
        c.positive("rail_half_length_y", self.rail_half_length_y, high=MAX_RAIL_HALF_LENGTH_M, unit=" m")
        c.positive("plumb_blend_time", self.plumb_blend_time, high=MAX_PLUMB_BLEND_TIME_S, unit=" s")
        if travelling_mass is not None:
            needed = travelling_mass * self.max_acceleration
            c.require(
                "max_force",
                self.max_force > needed,
                f"is {self.max_force:g} N; accelerating {travelling_mass:g} kg at max_acceleration "
                f"{self.max_acceleration:g} m/s^2 needs more than {needed:g} N",
            )

    def holds_plumb(self, actuation: str) -> bool:
        """Whether the controller's set point is the plumb one: the acceleration known
        (feed_forward), hold_plumb, and a platform that acts (actuation not none)."""
        return self.feed_forward and self.hold_plumb and actuation != "none"

    def rail_half_lengths(self) -> np.ndarray:
        return np.array([self.rail_half_length_x, self.rail_half_length_y])


@dataclasses.dataclass(kw_only=True)
class TrolleyMove:
    """Rest-to-rest trolley travel from `start`: to `goal`, or through `waypoints` (stopping at
    each), every straight leg with a trapezoidal (minimum-time) speed profile within the speed
    and acceleration limits (unset: the crane's)."""

    start: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])  # [x, y] [m]
    goal: list[float] | None = None  # [x, y] [m]
    waypoints: list[list[float]] | None = None  # [[x, y], ...] [m], after start
    max_speed: float | None = None  # [m/s]
    max_acceleration: float | None = None  # [m/s^2]
    start_time: float = 0.0  # [s]

    def check(self, c: Checker, crane: CraneConfig) -> None:
        c.vector("start", self.start, 2, what="a point [x, y]")
        c.require("", (self.goal is None) != (self.waypoints is None), "needs exactly one of goal and waypoints")
        if self.goal is not None:
            c.vector("goal", self.goal, 2, what="a point [x, y]")
        if self.waypoints is not None:
            c.require("waypoints", len(self.waypoints) > 0, "is empty; give at least one point [x, y]")
            for i, point in enumerate(self.waypoints):
                c.require(
                    f"waypoints[{i}]",
                    isinstance(point, (list, tuple, np.ndarray)),
                    f"must be a point [x, y], got {point!r}",
                )
                c.vector(f"waypoints[{i}]", point, 2, what="a point [x, y]")
        if self.max_speed is not None:
            c.positive("max_speed", self.max_speed, high=crane.max_speed, unit=" m/s (the crane's max_speed)")
        if self.max_acceleration is not None:
            c.positive(
                "max_acceleration",
                self.max_acceleration,
                high=crane.max_acceleration,
                unit=" m/s^2 (the crane's max_acceleration)",
            )
        c.nonnegative("start_time", self.start_time, unit=" s")
        rail = crane.rail_half_lengths()
        names = ["start"] + (
            ["goal"] if self.goal is not None else [f"waypoints[{i}]" for i in range(len(self.waypoints))]
        )
        for name, point in zip(names, self.points()):
            c.require(
                name,
                bool(np.all(np.abs(point) <= rail)),
                f"is {list(map(float, point))}, beyond the rails (|x| <= {rail[0]:g} m, |y| <= {rail[1]:g} m)",
            )

    def points(self) -> np.ndarray:
        """Start and every point to reach, (n + 1) x 2."""
        rest = [self.goal] if self.goal is not None else self.waypoints
        return np.array([self.start, *rest], dtype=float)

    def limits(self, crane: CraneConfig) -> tuple[float, float]:
        """(speed, acceleration) limits of this move."""
        return (
            crane.max_speed if self.max_speed is None else self.max_speed,
            crane.max_acceleration if self.max_acceleration is None else self.max_acceleration,
        )


@dataclasses.dataclass(kw_only=True)
class InputShaping:
    """Shaping of the trolley command: none, a ZV or ZVD shaper for the first (lowest) swing
    mode, or ZV/ZVD shapers for the two swing modes convolved. The modes come from the plant's
    linearization (`swing_modes`), not from the config."""

    kind: str = "none"
    # passive: the modes of the passive chain (`swing_modes`); closed_loop: the oscillatory
    # poles of the scenario's closed loop (the platform's controller on), docs/crane.md section 4.
    modes: str = "passive"

    def check(self, c: Checker) -> None:
        c.choice("kind", self.kind, SHAPING_KINDS)
        c.choice("modes", self.modes, SHAPING_MODES)
        if self.modes == "closed_loop":
            c.require(
                "kind",
                self.kind in CLOSED_LOOP_SHAPING_KINDS,
                f"is {self.kind!r}; allowed values with modes: closed_loop: {', '.join(CLOSED_LOOP_SHAPING_KINDS)}",
            )


# Swing modes and shapers.


@dataclasses.dataclass(frozen=True)
class SwingMode:
    frequency_hz: float  # undamped natural frequency
    damping_ratio: float

    @property
    def damped_frequency_hz(self) -> float:
        return self.frequency_hz * math.sqrt(1.0 - self.damping_ratio**2)


@dataclasses.dataclass(frozen=True)
class Shaper:
    """Impulses A_i at t_i (sum A_i = 1); the command is convolved with them."""

    amplitudes: tuple[float, ...]
    times: tuple[float, ...]

    @property
    def duration(self) -> float:
        return max(self.times)

    def convolve(self, other: "Shaper") -> "Shaper":
        pairs = {}
        for a, t in zip(self.amplitudes, self.times):
            for b, s in zip(other.amplitudes, other.times):
                key = round(t + s, 12)
                pairs[key] = pairs.get(key, 0.0) + a * b
        times = sorted(pairs)
        return Shaper(tuple(pairs[t] for t in times), tuple(times))

    def residual_vibration(self, mode: SwingMode) -> float:
        """V = |sum A_i exp((zeta w + i w_d) t_i)| / sum A_i: the residual amplitude of `mode`
        after the shaped impulse, relative to the unshaped one (0 for a perfect shaper)."""
        w = 2 * math.pi * mode.frequency_hz
        wd = 2 * math.pi * mode.damped_frequency_hz
        t = np.asarray(self.times)
        z = np.asarray(self.amplitudes) * np.exp(mode.damping_ratio * w * t) * np.exp(1j * wd * t)
        return float(abs(z.sum()) / np.exp(mode.damping_ratio * w * t.max()) / sum(self.amplitudes))


UNSHAPED = Shaper((1.0,), (0.0,))


def _K(mode: SwingMode) -> float:
    zeta = mode.damping_ratio
    return math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta**2))


def zv_shaper(mode: SwingMode) -> Shaper:
    """Zero vibration: [1, K] / (1 + K) at [0, T_d / 2]."""
    K, half = _K(mode), 0.5 / mode.damped_frequency_hz
    return Shaper((1 / (1 + K), K / (1 + K)), (0.0, half))


def zvd_shaper(mode: SwingMode) -> Shaper:
    """Zero vibration and derivative: [1, 2K, K^2] / (1 + K)^2 at [0, T_d / 2, T_d]."""
    K, half = _K(mode), 0.5 / mode.damped_frequency_hz
    s = (1 + K) ** 2
    return Shaper((1 / s, 2 * K / s, K**2 / s), (0.0, half, 2 * half))


def design_shaper(kind: str, modes: list[SwingMode]) -> Shaper:
    """The shaper of `kind` (SHAPING_KINDS) for `modes` (lowest first, as `swing_modes` gives
    them): one-mode kinds shape modes[0], two-mode kinds modes[0] and modes[1] convolved."""
    if kind not in SHAPING_KINDS:
        raise ValueError(f"shaping kind is {kind!r}; allowed values: {', '.join(SHAPING_KINDS)}")
    if kind == "none":
        return UNSHAPED
    single = zv_shaper if kind.startswith("zv_") or kind == "zv" else zvd_shaper
    needed = 2 if kind.endswith("_two_modes") else 1
    if len(modes) < needed:
        raise ValueError(f"shaping {kind} needs {needed} swing modes; the plant has {len(modes)}")
    shaper = single(modes[0])
    if needed == 2:
        shaper = shaper.convolve(single(modes[1]))
    return shaper


def fixed_suspension_model(plant: MultibodyPlant, plant_context=None):
    """The fixed-suspension 5-DOF plant (urdf/suspended_platform.urdf) with the masses and
    inertias of `plant` (the crane or fixed model) in `plant_context` (default: its default
    context), bodies matched by name: (fixed_plant, fixed_context)."""
    if plant_context is None:
        plant_context = plant.CreateDefaultContext()
    fixed = MultibodyPlant(time_step=0.0)
    add_mechanism(fixed, get_mechanism("suspended_platform"))
    fixed.Finalize()
    context = fixed.CreateDefaultContext()
    for index in fixed.GetBodyIndices(fixed.GetModelInstanceByName("suspended_platform")):
        body = fixed.get_body(index)
        source = plant.GetBodyByName(body.name()).CalcSpatialInertiaInBodyFrame(plant_context)
        body.SetSpatialInertiaInBodyFrame(
            context, SpatialInertia(source.get_mass(), source.get_com(), source.get_unit_inertia())
        )
    return fixed, context


def oscillatory_modes(poles, *, rel_tol: float = 1e-6) -> list[SwingMode]:
    """The distinct oscillatory modes among the eigenvalues `poles` of a linearized system,
    lowest natural frequency first: f = |lambda| / 2 pi, zeta = -Re lambda / |lambda| (0 for an
    unstable or undamped pair). Pairs equal to rel_tol in f and zeta (the x and y swings of a
    symmetric chain) are one mode."""
    eig = np.asarray(poles, dtype=complex)
    eig = eig[eig.imag > 1e-9 * np.maximum(1.0, np.abs(eig))]
    modes: list[SwingMode] = []
    for lam in sorted(eig, key=abs):
        f = float(abs(lam) / (2 * math.pi))
        zeta = max(0.0, float(-lam.real / abs(lam)))
        if modes and abs(f - modes[-1].frequency_hz) <= rel_tol * f and abs(zeta - modes[-1].damping_ratio) <= rel_tol:
            continue
        modes.append(SwingMode(frequency_hz=f, damping_ratio=zeta))
    return modes


def swing_modes(plant: MultibodyPlant, plant_context=None, *, rel_tol: float = 1e-6) -> list[SwingMode]:
    """The distinct oscillatory modes of the passive suspended chain (no platform wrench, the
    suspension point held still) about rest, lowest first: Drake's `Linearize` of the fixed
    model with the parameters of `plant` in `plant_context`. The x and y swings have the same
    modes when the platform's I_xx = I_yy (each eigenvalue pair is then double)."""
    fixed, context = fixed_suspension_model(plant, plant_context)
    fixed.SetPositionsAndVelocities(context, np.zeros(fixed.num_multibody_states()))
    linear = Linearize(
        fixed, context, input_port_index=InputPortSelection.kNoInput, output_port_index=OutputPortSelection.kNoOutput
    )
    return oscillatory_modes(np.linalg.eigvals(linear.A()), rel_tol=rel_tol)


# The trolley command.


def _legs(move: TrolleyMove, crane: CraneConfig):
    """Per leg (start time, duration of accelerating, of cruising, acceleration vector)."""
    v_max, a_max = move.limits(crane)
    t, legs = move.start_time, []
    points = move.points()
    for p0, p1 in zip(points[:-1], points[1:]):
        d = float(np.linalg.norm(p1 - p0))
        if d == 0.0:
            continue
        direction = (p1 - p0) / d
        if d >= v_max**2 / a_max:  # reaches the speed limit: trapezoid
            t_acc, t_cruise = v_max / a_max, d / v_max - v_max / a_max
        else:  # triangle
            t_acc, t_cruise = math.sqrt(d / a_max), 0.0
        legs.append((t, t_acc, t_cruise, a_max * direction))
        t += 2 * t_acc + t_cruise
    return legs, t


def _acceleration_pulses(move, crane):
    """(begin, length, acceleration vector) of the piecewise-constant unshaped acceleration."""
    legs, end = _legs(move, crane)
    pulses = []
    for t0, t_acc, t_cruise, a in legs:
        pulses.append((t0, t_acc, a))
        pulses.append((t0 + t_acc + t_cruise, t_acc, -a))
    return pulses, end


def _profile(pulses, start, t):
    """Position and velocity (2 x N each) at times t of the unshaped command."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    p = np.repeat(np.asarray(start, float)[:, None], len(t), axis=1)
    v = np.zeros_like(p)
    for begin, length, a in pulses:
        tau = np.maximum(t - begin, 0.0)
        inside = np.minimum(tau, length)
        v += np.outer(a, inside)
        p += np.outer(a, 0.5 * inside**2 + length * np.maximum(tau - length, 0.0))
    return p, v


@dataclasses.dataclass(frozen=True)
class TrolleyCommand:
    trajectory: PiecewisePolynomial  # trolley [x, y] [m]; its derivatives are speed, acceleration
    end_time: float  # when the (shaped) command comes to rest at the goal [s]
    shaper: Shaper


def MakeTrolleyCommand(
    move: TrolleyMove, crane: CraneConfig, shaper: Shaper = UNSHAPED, *, duration: float = 0.0
) -> TrolleyCommand:
    """The trolley's position command: the rest-to-rest trapezoidal profile of `move`
    convolved with `shaper`, x_s(t) = sum_i A_i x(t - t_i), over [0, max(duration, end)].
    Piecewise quadratic, so a cubic Hermite through its breakpoints is exact (so are its first
    and second derivatives)."""
    pulses, end = _acceleration_pulses(move, crane)
    breaks = {0.0, move.start_time, end}
    for begin, length, _ in pulses:
        breaks.update((begin, begin + length))
    knots = {round(b + ti, 12) for b in breaks for ti in shaper.times}
    end_shaped = end + shaper.duration
    final = max(duration, end_shaped)
    knots = np.array(sorted(k for k in knots | {0.0, final} if 0.0 <= k <= final))
    if len(knots) < 2:
        knots = np.array([0.0, max(final, 1.0)])
    p = np.zeros((2, len(knots)))
    v = np.zeros((2, len(knots)))
    for amplitude, delay in zip(shaper.amplitudes, shaper.times):
        pi, vi = _profile(pulses, move.start, knots - delay)
        p += amplitude * pi
        v += amplitude * vi
    return TrolleyCommand(PiecewisePolynomial.CubicHermite(knots, p, v), end_shaped, shaper)


# Diagram blocks.


def AddJointStateSelector(
    builder: DiagramBuilder, plant: MultibodyPlant, joints, *, name: str = "joint_state_selector"
) -> OutputPort:
    """(q, v) of the named single-DOF joints, in the given order, out of the plant's state
    (a MatrixGain from plant.get_state_output_port())."""
    nq = plant.num_positions()
    D = np.zeros((2 * len(joints), plant.num_multibody_states()))
    for i, joint_name in enumerate(joints):
        joint = plant.GetJointByName(joint_name)
        if joint.num_positions() != 1 or joint.num_velocities() != 1:
            raise ValueError(f"joint {joint_name!r} has {joint.num_positions()} positions; the selector needs 1")
        D[i, joint.position_start()] = 1.0
        D[len(joints) + i, nq + joint.velocity_start()] = 1.0
    selector = builder.AddNamedSystem(name, MatrixGain(D))
    builder.Connect(plant.get_state_output_port(), selector.get_input_port())
    return selector.get_output_port()


@dataclasses.dataclass(frozen=True)
class CranePorts:
    trolley_command: OutputPort  # [x, y, xdot, ydot] commanded [m, m/s]
    trolley_acceleration_W: OutputPort  # commanded acceleration of the suspension point in W [m/s^2], 3
    trolley_state: OutputPort  # [x, y, xdot, ydot] of the plant's trolley
    drive_force: OutputPort  # [F_x, F_y] applied by the drive (after the limit) [N]
    command: TrolleyCommand  # the trajectory, its end time and the shaper


def travelling_mass(plant: MultibodyPlant, plant_context, crane: CraneConfig) -> float:
    """The mass the drive moves: the plant's total (the trolley at crane.trolley_mass if set)."""
    total = plant.CalcTotalMass(plant_context)
    if crane.trolley_mass is not None:
        total += crane.trolley_mass - plant.GetBodyByName(TROLLEY_BODY).get_mass(plant_context)
    return float(total)


def apply_crane_parameters(plant: MultibodyPlant, plant_context, crane: CraneConfig) -> None:
    """Writes crane.trolley_mass (if set) into the plant's context (the URDF keeps 300 kg)."""
    if crane.trolley_mass is not None:
        body = plant.GetBodyByName(TROLLEY_BODY)
        M = body.default_spatial_inertia()
        body.SetSpatialInertiaInBodyFrame(
            plant_context, SpatialInertia(crane.trolley_mass, M.get_com(), M.get_unit_inertia())
        )


def AddCraneDrive(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    crane: CraneConfig,
    move: TrolleyMove,
    shaping: InputShaping,
    *,
    duration: float,
    plant_context=None,
    modes: list[SwingMode] | None = None,
) -> CranePorts:
    """The trolley command (shaped for the swing modes of `plant` with the parameters in
    `plant_context`, default its default context) and the drive: per axis
    F = sat(m a_cmd + k_p (x_cmd - x) + k_d (v_cmd - v), +-max_force), with m the travelling
    mass, k_p = m w^2, k_d = 2 zeta m w, w = 2 pi bandwidth_hz; connected to the plant's
    actuation input (the drive owns it: the trolley joints are the crane plant's only
    actuated joints). `modes`: what the shaper is designed for (None: the passive chain's
    `swing_modes` of `plant` in `plant_context`)."""
    c = Checker("crane")
    if plant_context is None:
        plant_context = plant.CreateDefaultContext()
    m = travelling_mass(plant, plant_context, crane)
    crane.check(c, travelling_mass=m)
    move.check(c.at("move"), crane)
    shaping.check(c.at("shaping"))
    for joint_name, half in zip(TROLLEY_JOINTS, crane.rail_half_lengths()):
        joint = plant.GetJointByName(joint_name)
        if half > joint.position_upper_limits()[0] or -half < joint.position_lower_limits()[0]:
            c.fail(
                f"rail_half_length_{joint_name[-1]}",
                f"is {half:g} m, beyond the joint {joint_name}'s limits "
                f"[{joint.position_lower_limits()[0]:g}, {joint.position_upper_limits()[0]:g}] m",
            )
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        if actuator.joint().name() in TROLLEY_JOINTS and crane.max_force > actuator.effort_limit():
            c.fail(
                "max_force",
                f"is {crane.max_force:g} N, above the actuator {actuator.name()}'s effort limit "
                f"{actuator.effort_limit():g} N (the URDF's)",
            )
    passive_design = modes is None
    if passive_design:
        modes = swing_modes(plant, plant_context) if shaping.kind != "none" else []
    if passive_design and shaping.kind != "none" and len(modes) > 2:
        raise ValueError(
            f"the x and y swings have different modes ({len(modes)} distinct; platform I_xx != I_yy?); "
            "one shaper cannot cancel them all"
        )
    command = MakeTrolleyCommand(move, crane, design_shaper(shaping.kind, modes), duration=duration)

    source = builder.AddNamedSystem("trolley_command", TrajectorySource(command.trajectory, output_derivative_order=2))
    split = builder.AddNamedSystem("trolley_command_split", Demultiplexer([4, 2]))
    builder.Connect(source.get_output_port(), split.get_input_port())
    desired, acceleration = split.get_output_port(0), split.get_output_port(1)
    to_world = builder.AddNamedSystem("trolley_acceleration_W", MatrixGain(np.vstack((np.eye(2), np.zeros((1, 2))))))
    builder.Connect(acceleration, to_world.get_input_port())

    state = AddJointStateSelector(builder, plant, TROLLEY_JOINTS, name="trolley_state")
    w = 2 * math.pi * crane.bandwidth_hz
    pid = builder.AddNamedSystem(
        "trolley_pd",
        PidController(kp=np.full(2, m * w**2), ki=np.zeros(2), kd=np.full(2, 2 * crane.damping_ratio * m * w)),
    )
    builder.Connect(state, pid.get_input_port_estimated_state())
    builder.Connect(desired, pid.get_input_port_desired_state())
    feed_forward = builder.AddNamedSystem("trolley_feed_forward", MatrixGain(m * np.eye(2)))
    builder.Connect(acceleration, feed_forward.get_input_port())
    demand = builder.AddNamedSystem("trolley_force_demand", Adder(2, 2))
    builder.Connect(pid.get_output_port_control(), demand.get_input_port(0))
    builder.Connect(feed_forward.get_output_port(), demand.get_input_port(1))
    limit = builder.AddNamedSystem(
        "trolley_force_limit", Saturation(np.full(2, -crane.max_force), np.full(2, crane.max_force))
    )
    builder.Connect(demand.get_output_port(), limit.get_input_port())

    B = np.zeros((plant.num_actuated_dofs(), 2))
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        if actuator.joint().name() in TROLLEY_JOINTS:
            B[actuator.input_start(), TROLLEY_JOINTS.index(actuator.joint().name())] = 1.0
    if not np.array_equal(B.sum(axis=0), np.ones(2)) or plant.num_actuated_dofs() != 2:
        raise ValueError(f"the plant's actuators must be exactly one on each of {', '.join(TROLLEY_JOINTS)}")
    to_actuation = builder.AddNamedSystem("trolley_actuation", MatrixGain(B))
    builder.Connect(limit.get_output_port(), to_actuation.get_input_port())
    builder.Connect(to_actuation.get_output_port(), plant.get_actuation_input_port())
    return CranePorts(desired, to_world.get_output_port(), state, limit.get_output_port(), command)


# Feed-forward of the suspension point's acceleration.


def base_acceleration_generalized_forces(plant: MultibodyPlant, plant_context, a_W) -> np.ndarray:
    """tau_a = -m J_com^T a_W (nv-vector): the generalized force of the uniform inertial field
    -a_W on every body of `plant` (the fixed 5-DOF model), i.e. the effect of a translating,
    non-rotating suspension point accelerating at a_W (docs/crane.md). Works on float and
    AutoDiffXd plants."""
    W = plant.world_frame()
    J = plant.CalcJacobianCenterOfMassTranslationalVelocity(plant_context, JacobianWrtVariable.kV, W, W)
    return -plant.CalcTotalMass(plant_context) * (J.T @ np.asarray(a_W))


# The set point that holds the load plumb below an accelerating suspension point.

PLUMB_JOINTS = ("q1", "q2", "q4", "q5")  # the unknowns of the plumb equilibrium; q3 (yaw) is given


def plumb_equilibrium(
    plant: MultibodyPlant, plant_context, a_W, *, q3: float = 0.0, tol: float = 1e-12, max_iterations: int = 30
) -> np.ndarray:
    """q (5) of the fixed 5-DOF model `plant` (parameters in `plant_context`) at which, with the
    suspension point accelerating at a_W (3, horizontal), (i) the passive joints q4, q5 feel no
    torque from the effective field g - a_W (cable 2 hangs along it, so they can rest there) and
    (ii) the load's origin is directly below the suspension point (its horizontal deviation from
    plumb is zero); the yaw q3 is given. The output joints q1, q2 are held there by the
    platform's wrench. Newton's method on those four equations from q = 0 (central-difference
    Jacobian); raises ValueError if it does not converge (docs/crane.md section 7). Leaves the
    positions in `plant_context` at the answer."""
    a_W = np.asarray(a_W, dtype=float).reshape(3)
    if not np.all(np.isfinite(a_W)) or a_W[2] != 0.0:
        raise ValueError(f"a_W must be a finite horizontal acceleration [ax, ay, 0], got {a_W}")
    context = plant_context
    index = {name: plant.GetJointByName(name).position_start() for name in SUSPENDED_JOINTS}
    passive = [plant.GetJointByName(name).velocity_start() for name in ("q4", "q5")]
    load = plant.GetBodyByName(LOAD_BODY).body_frame()
    world = plant.world_frame()
    q = np.zeros(plant.num_positions())
    q[index["q3"]] = q3

    def torques_and_offset(z):
        """The effective field's torques on q4, q5 [N m] and the load's horizontal offset [m]."""
        for name, value in zip(PLUMB_JOINTS, z):
            q[index[name]] = value
        plant.SetPositions(context, q)
        tau = plant.CalcGravityGeneralizedForces(context) + base_acceleration_generalized_forces(plant, context, a_W)
        return tau[passive], plant.CalcPointsPositions(context, load, np.zeros(3), world).ravel()[:2]

    # Torques in units of gravity's torque on q4 at 90 degrees (m g of cable 2 and load times
    # their lever), so that both residuals are lengths of order L2.
    scale = abs(float(torques_and_offset([0.0, 0.0, math.pi / 2, 0.0])[0][0])) or 1.0

    def residual(z):
        tau, offset = torques_and_offset(z)
        return np.concatenate((tau / scale, offset))

    z = np.zeros(4)
    r = residual(z)
    h = 1e-6
    for _ in range(max_iterations):
        if np.max(np.abs(r)) <= tol:
            break
        J = np.column_stack([(residual(z + h * e) - residual(z - h * e)) / (2 * h) for e in np.eye(4)])
        z = z - np.linalg.solve(J, r)
        r = residual(z)
    if np.max(np.abs(r)) <= tol:
        return q.copy()
    raise ValueError(f"plumb_equilibrium did not converge for a_W = {a_W} (residual {np.max(np.abs(r)):.3g})")


def plumb_reference(
    command: TrolleyCommand, plant: MultibodyPlant, plant_context, x_ref, *, blend_time: float
) -> PiecewisePolynomial:
    """The controller's reference when it knows the trolley's commanded acceleration: the
    positions q_ref (n rows): q3 the set point's (x_ref; its other positions are zero by the
    scenario's check), q1, q2, q4, q5 the `plumb_equilibrium` of the commanded acceleration
    averaged over a window of `blend_time` centred on t,
    a_s(t) = (v_cmd(t + T/2) - v_cmd(t - T/2)) / T (the command is known ahead). a_s is
    piecewise linear; q_ref is the plumb equilibrium at its knots, linear in between (a
    first-order hold: its derivative is v_ref, for a TrajectorySource of derivative order 1).
    The average turns the acceleration's steps into ramps the chain can follow, with a
    consistent v_ref (docs/crane.md section 7.1). `plant` is the controller's model (the fixed
    5-DOF plant)."""
    if not blend_time > 0.0:
        raise ValueError(f"blend_time must be positive, got {blend_time}")
    x_ref = np.asarray(x_ref, dtype=float)
    q3 = x_ref[plant.GetJointByName("q3").position_start()]
    trajectory = command.trajectory
    t_begin, t_end = trajectory.start_time(), trajectory.end_time()
    half = 0.5 * blend_time
    breaks = np.asarray(trajectory.get_segment_times())
    knots = np.unique(np.clip(np.concatenate((breaks - half, breaks + half, [t_begin, t_end])), t_begin, t_end))

    def speed(t):
        return np.asarray(trajectory.EvalDerivative(float(np.clip(t, t_begin, t_end)), 1)).ravel()

    cache: dict[tuple[float, float], np.ndarray] = {}
    values = []
    for t in knots:
        a = (speed(t + half) - speed(t - half)) / blend_time
        key = (round(float(a[0]), 12), round(float(a[1]), 12))
        if key not in cache:
            cache[key] = plumb_equilibrium(plant, plant_context, [key[0], key[1], 0.0], q3=q3)
        values.append(cache[key])
    return PiecewisePolynomial.FirstOrderHold(knots, np.column_stack(values))
