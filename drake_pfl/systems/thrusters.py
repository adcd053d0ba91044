"""The platform's real actuators: unidirectional thrusters, allocation, motor lag, limits, energy.

The paper (arXiv 2510.14072, section II) makes the planar wrench u = [Fx, Fy, tau_z] with
unidirectional thrusters turned +-90 deg about the platform's radial arms, so that every
thrust is horizontal and tangential. This module replaces the ideal actuation
(`platform_actuation.MakePlatformActuation`, u applied exactly at any size) by

    wrench u (frame C) ─► thrust_allocation ─► [hold] ─► motor lag ─► Saturation ─► Propeller ─► plant
    state ─────────────────────┘   ▲                                      │ thrust
                                   └────── u_realized (frame C) ◄─────────┘

In the sampled closed loop the allocation runs in the flight controller's update instead
(`PflController(..., thrusters=)`, its mixer, calling `ThrustAllocation.CalcThrustCommand`), and
the loop adds only what follows it (`AddThrusterMotors`: C++ systems only).

Geometry (platform frame P, the body frame of the URDF body `platform`): thruster i sits at
p_i = r [cos a_i, sin a_i, 0] (arm angle a_i from x_P towards y_P). Its thrust axis starts
along +z_P and is turned by turn_i * 90 deg about the outward radial axis e_r,i
(right-hand rule), so it points along d_i = -turn_i e_t,i with e_t,i = [-sin a_i, cos a_i, 0]:
turn +1 pushes clockwise seen from above (tau_z = -r f_i), turn -1 counter-clockwise. The
allocation matrix B_P (3 x N) has columns [d_i,x, d_i,y, (p_i x d_i)_z] = [d_i,x, d_i,y, -turn_i r].
Rotor i's reaction torque on the platform is spin_i k f_i along d_i (k: drag-torque ratio):
horizontal, so it is no part of u (docs/thrusters.md).

Allocation (frame C to P by the yaw read from the `state` input): exact whenever u is
feasible, among the exact solutions the one of minimum total thrust; otherwise, in this
priority: keep tau_z and the direction of the force and scale the force down as little as
possible; if tau_z alone is infeasible, make the largest tau_z of its sign with zero force.
Four thrusters with a positive null vector use a closed form (Python floats, exact ratios for
the scale); any other set a QP (Drake MathematicalProgram, Clarabel). On float, R_PC is the
closed form Rz(offset + sign q_yaw) that `find_yaw_map` fits and verifies against the nominal
plant's kinematics (frames by name; for the suspended platform Rz(pi/2 - q3), for the planar
mechanism the constant Rz(pi/2)); without one, and on AutoDiffXd, the plant's kinematics.
The float path of the four-thruster closed form with that rotation is compiled (numba,
`closed_form_kernel`, the same operations in the same order) after COMPILE_AFTER_CALLS calls;
the Python path stays its reference (docs/performance.md).

Everything after the allocation is a Drake C++ primitive (FirstOrderLowPassFilter,
Saturation, Propeller); the allocation is a TemplateSystem over float and AutoDiffXd, so
Drake's Linearize differentiates the loop (whose only thruster states are the motor lags).
Electrical power and energy are functions of the logged thrust (`electrical_power`,
`electrical_energy`), not part of the diagram; `realized_wrench` gives `u_realized` for
logged samples at once.
"""

import copy
import dataclasses
import math
import operator

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant, Propeller, PropellerInfo
from pydrake.solvers import ClarabelSolver, MathematicalProgram
from pydrake.systems.framework import DiagramBuilder, InputPort, LeafSystem_, OutputPort
from pydrake.systems.primitives import (
    FirstOrderLowPassFilter,
    Saturation,
    ZeroOrderHold,
)
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_pfl.checks import Checker
from drake_pfl.model import PLATFORM_BODY, WRENCH_COMPONENT_ROWS, WRENCH_FRAME, get_mechanism, make_plant
from drake_pfl.systems import compiled
from drake_pfl.systems.wind import AIR_DENSITY

THRUSTERS = "thrusters"
INCH = 0.0254  # [m]
# The URDF's propellers sit at the arm tips (+-0.30, +-0.30) m of the platform frame.
_URDF_ARM_TIP = 0.30  # [m] per axis
_FOUR_ARM_ANGLES_DEG = (45.0, 135.0, 225.0, 315.0)
# Index of Fx, Fy, tau_z in the planar wrench [Fx, Fy, tau_z] (spatial rows [w; v] -> u).
_PLANAR_INDEX = {"fx": 0, "fy": 1, "tz": 2}
assert set(_PLANAR_INDEX) == set(WRENCH_COMPONENT_ROWS)


@dataclasses.dataclass(kw_only=True)
class ThrustersConfig:
    """The platform's thrusters (docs/thrusters.md). Defaults: the paper's platform (4.06 kg,
    15-inch propellers) with the four-thruster preset; sources in docs/thrusters.md."""

    count: int = 4
    arm_radius: float = _URDF_ARM_TIP * math.sqrt(2.0)  # [m], platform centre to rotor hub
    # Arm angle of each thruster in the platform frame, from x_P towards y_P [deg].
    arm_angles_deg: list[float] = dataclasses.field(default_factory=lambda: list(_FOUR_ARM_ANGLES_DEG))
    # Sign of each +-90 deg turn of the thrust axis about the outward arm (right-hand rule):
    # +1 thrusts clockwise seen from above (negative tau_z), -1 counter-clockwise.
    turn_signs: list[int] = dataclasses.field(default_factory=lambda: [1, -1, 1, -1])
    # Rotor spin: the reaction torque on the platform is spin * drag_torque_ratio * thrust
    # along the thrust axis.
    spin_directions: list[int] = dataclasses.field(default_factory=lambda: [1, -1, 1, -1])
    max_thrust: float = 28.0  # [N] per thruster (about 2.9 kgf: MN4014-class motor, 15x5 prop, 6S)
    min_thrust: float = 0.0  # [N] per thruster (0: unidirectional, idling allowed)
    time_constant: float = 0.095  # [s] first-order motor lag (0: none)
    drag_torque_ratio: float = 0.018  # [m] rotor reaction torque per newton of thrust
    propeller_diameter: float = 15.0 * INCH  # [m]
    figure_of_merit: float = 0.6  # [-] hover figure of merit of the propeller
    motor_efficiency: float = 0.8  # [-] motor and ESC together
    air_density: float = AIR_DENSITY  # [kg/m^3]

    def has_motor_lag(self) -> bool:
        """A first-order lag between command and thrust (else the thrust is the limited command)."""
        return self.time_constant > 0.0

    def check(self, c: Checker) -> None:
        c.integer("count", self.count, low=1)
        n = self.count
        c.positive("arm_radius", self.arm_radius, unit=" m")
        c.vector("arm_angles_deg", self.arm_angles_deg, n, what=f"count = {n}")
        for name in ("turn_signs", "spin_directions"):
            values = getattr(self, name)
            c.vector(name, values, n, what=f"count = {n}")
            c.require(name, all(v in (1, -1) for v in values), f"entries must be +1 or -1, got {list(values)}")
        c.nonnegative("min_thrust", self.min_thrust, unit=" N")
        c.positive("max_thrust", self.max_thrust, unit=" N")
        c.require(
            "max_thrust",
            self.max_thrust > self.min_thrust,
            f"must exceed min_thrust = {self.min_thrust:g} N, got {self.max_thrust:g} N",
        )
        c.nonnegative("time_constant", self.time_constant, unit=" s")
        c.nonnegative("drag_torque_ratio", self.drag_torque_ratio, unit=" m")
        c.positive("propeller_diameter", self.propeller_diameter, unit=" m")
        c.positive("figure_of_merit", self.figure_of_merit, high=1.0)
        c.positive("motor_efficiency", self.motor_efficiency, high=1.0)
        c.positive("air_density", self.air_density, unit=" kg/m^3")
        B = allocation_matrix(self)
        rank = np.linalg.matrix_rank(B, tol=1e-9 * self.arm_radius)
        c.require(
            "arm_angles_deg",
            rank == 3,
            f"gives thrust directions and arms of rank {rank} < 3: the thrusters cannot make "
            "every planar wrench [Fx, Fy, tau_z]",
        )
        margin = _zero_wrench_margin(B, self.min_thrust, self.max_thrust)
        c.require(
            "turn_signs",
            margin > 1e-9 * (self.max_thrust - self.min_thrust),
            f"{list(self.turn_signs)} with these arms cannot make every small planar wrench with "
            f"thrusts in [{self.min_thrust:g}, {self.max_thrust:g}] N (no thrusts strictly inside "
            "the limits cancel out; e.g. all turns of the same sign)",
        )


def four_thrusters(**overrides) -> ThrustersConfig:
    """Four thrusters on arms 90 deg apart with alternating turns (and spins): the thrusts
    [1, 1, 1, 1] cancel, so non-negative thrusts span every planar wrench."""
    return ThrustersConfig(**overrides)


def eight_thrusters(**overrides) -> ThrustersConfig:
    """Eight thrusters, a pair per arm (arms 90 deg apart) turned opposite ways, so each arm
    pushes both ways; the pair's rotors spin the same way (their reaction torques cancel
    when the pair's thrusts are equal) and the spin alternates from arm to arm."""
    values = dict(
        count=8,
        arm_angles_deg=[a for a in _FOUR_ARM_ANGLES_DEG for _ in range(2)],
        turn_signs=[1, -1] * 4,
        spin_directions=[1, 1, -1, -1] * 2,
    )
    values.update(overrides)
    return ThrustersConfig(**values)


# Geometry, in the platform frame P.
def thrust_axes_P(config: ThrustersConfig) -> np.ndarray:
    """d_i (N x 3): unit thrust direction of each thruster, -turn_i e_t,i."""
    a = np.radians(np.asarray(config.arm_angles_deg, dtype=float))
    turn = np.asarray(config.turn_signs, dtype=float)
    return np.column_stack((turn * np.sin(a), -turn * np.cos(a), np.zeros_like(a)))


def thruster_positions_P(config: ThrustersConfig) -> np.ndarray:
    """p_PoTi_P (N x 3): rotor hub of each thruster."""
    a = np.radians(np.asarray(config.arm_angles_deg, dtype=float))
    return config.arm_radius * np.column_stack((np.cos(a), np.sin(a), np.zeros_like(a)))


def allocation_matrix(config: ThrustersConfig) -> np.ndarray:
    """B_P (3 x N): [Fx, Fy, tau_z] in P = B_P f, columns [d_i,x, d_i,y, (p_i x d_i)_z]."""
    d = thrust_axes_P(config)
    p = thruster_positions_P(config)
    return np.vstack((d[:, 0], d[:, 1], np.cross(p, d)[:, 2]))


def _zero_wrench_margin(B, f_min, f_max) -> float:
    """The largest t with B f = 0 and f_min + t <= f <= f_max - t (an LP): positive iff the
    zero wrench is inside the set of makeable wrenches, i.e. (with rank B = 3) iff every
    small planar wrench can be made within the limits."""
    n = B.shape[1]
    prog = MathematicalProgram()
    f = prog.NewContinuousVariables(n, "f")
    t = prog.NewContinuousVariables(1, "t")
    prog.AddLinearEqualityConstraint(B, np.zeros(3), f)
    ones = np.ones((n, 1))
    prog.AddLinearConstraint(
        np.hstack((np.eye(n), -ones)), np.full(n, f_min), np.full(n, np.inf), np.concatenate((f, t))
    )
    prog.AddLinearConstraint(
        np.hstack((np.eye(n), ones)), np.full(n, -np.inf), np.full(n, f_max), np.concatenate((f, t))
    )
    prog.AddBoundingBoxConstraint(-np.inf, 0.5 * (f_max - f_min), t)
    prog.AddLinearCost([-1.0], t)
    result = ClarabelSolver().Solve(prog)
    return float(result.GetSolution(t)[0]) if result.is_success() else -np.inf


# The four-thruster closed form with the yaw rotation, compiled (numba, when installed): the
# operations of `ThrustAllocation.CalcThrustCommandFloats` and `ThrustAllocator.closed_form_floats`
# (with `_largest_scale`) in the same order, so the same floats, written into f (4,): a caller's
# array, not a new one, which spares numba's boxing of a returned array (about 1 us a call).
# Compiled when first taken up and cached on disk (docs/performance.md).
def closed_form_kernel(u, angle, Q, low, high, nvec, tau_low, tau_high, f_min, f_max, f):  # pragma: no cover
    c, s = math.cos(angle), math.sin(angle)
    fx, fy, tz = u[0], u[1], u[2]
    fx, fy = c * fx - s * fy, s * fx + c * fy  # R_PC [fx, fy]
    P = np.empty(4)
    for i in range(4):
        P[i] = Q[i, 0] * fx + Q[i, 1] * fy + Q[i, 2] * tz
    lo = max(low[0] - P[0], low[1] - P[1], low[2] - P[2], low[3] - P[3])
    if lo > min(high[0] - P[0], high[1] - P[1], high[2] - P[2], high[3] - P[3]):
        if tz > tau_high or tz < tau_low:
            t = tau_high if tz > 0.0 else tau_low
            for i in range(4):
                P[i] = Q[i, 0] * 0.0 + Q[i, 1] * 0.0 + Q[i, 2] * t
        else:
            T = np.empty(4)
            R = np.empty(4)
            for i in range(4):
                T[i] = Q[i, 0] * 0.0 + Q[i, 1] * 0.0 + Q[i, 2] * tz
                R[i] = P[i] - T[i]
            # _largest_scale(T, R)
            tol = 1e-15 * (1.0 + max(abs(R[0]), abs(R[1]), abs(R[2]), abs(R[3])))
            scale = 1.0
            for i in range(4):
                for j in range(i + 1, 4):
                    h = R[j] - R[i]
                    if h > tol:
                        cap = ((high[j] - T[j]) - (low[i] - T[i])) / h
                    elif h < -tol:
                        cap = ((low[j] - T[j]) - (high[i] - T[i])) / h
                    else:
                        continue
                    if cap < scale:
                        scale = cap
            if not scale > 0.0:
                scale = 0.0
            for i in range(4):
                P[i] = T[i] + scale * R[i]
        lo = max(low[0] - P[0], low[1] - P[1], low[2] - P[2], low[3] - P[3])
    for i in range(4):
        f[i] = nvec[i] * (P[i] + lo)
    if min(f[0], f[1], f[2], f[3]) < f_min or max(f[0], f[1], f[2], f[3]) > f_max:  # only round-off
        for i in range(4):
            f[i] = min(max(f[i], f_min), f_max)


_COMPILED = {}  # "closed_form": the compiled closed_form_kernel, or None without numba
# Calls of the Python float path before an allocation takes up the compiled kernel
# (drake_pfl/systems/compiled.py).
COMPILE_AFTER_CALLS = compiled.COMPILE_AFTER_CALLS


def _warm_up_closed_form():
    return np.zeros(3), 0.0, np.zeros((4, 3)), np.zeros(4), np.ones(4), np.ones(4), -1.0, 1.0, 0.0, 1.0, np.empty(4)


def compiled_closed_form():
    """`closed_form_kernel` compiled by numba (cached on disk), or None when numba is not
    installed or DRAKE_PFL_NO_NUMBA is set (then the float path stays in Python)."""
    return compiled.compiled(
        _COMPILED,
        "closed_form",
        closed_form_kernel,
        _warm_up_closed_form,
        what="ThrustAllocation: the compiled kernel",
        fallback="Python",
    )


# The unordered pairs (i, j), i < j, of four thrusters.
_PAIRS_OF_FOUR = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


class ThrustAllocator:
    """Thrusts f (N) for a planar wrench u_P = [Fx, Fy, tau_z] in the platform frame P, with
    f_min <= f <= f_max (see the module docstring for the priority when u_P is infeasible).

    `solve` uses the closed form when the set has four thrusters with a positive null vector
    (`has_closed_form`), else the QP; `solve_closed_form` and `solve_qp` are both public."""

    # Weight of 1/2 |f|^2 against the total thrust in the QP, per newton of the thrust range:
    # it makes the minimum-total-thrust solution unique (the eight-thruster set has many),
    # and moves the total by at most about this fraction of it.
    QP_REGULARIZATION = 1e-6
    # The QP at the largest feasible scale found by the LP is solved at this fraction less.
    SCALE_BACKOFF = 1e-7

    def __init__(self, config: ThrustersConfig):
        self.config = copy.deepcopy(config)
        self.B = allocation_matrix(config)
        self.f_min, self.f_max = float(config.min_thrust), float(config.max_thrust)
        self.num_thrusters = n = self.B.shape[1]
        self.B_pinv = np.linalg.pinv(self.B)
        null = np.linalg.svd(self.B)[2][3:].T  # (n, n - 3): null space of B
        self._null = None
        if n == 4:
            v = null[:, 0] * np.sign(null[:, 0].sum())
            if (v > 1e-12).all():
                self._null = v / v.min()
        # Python floats for the float paths (no per-call numpy): the rows of B, and for the
        # closed form the null vector n, the rows of B^+ divided by n_i (Q_i = B^+_i / n_i) and
        # the limits divided by n_i.
        self._B_rows = tuple(tuple(float(x) for x in row) for row in self.B)
        if self._null is not None:
            self._n = tuple(float(v) for v in self._null)
            self._Q = tuple(tuple(float(x) / ni for x in row) for row, ni in zip(self.B_pinv, self._n))
            self._low = tuple(self.f_min / ni for ni in self._n)
            self._high = tuple(self.f_max / ni for ni in self._n)
            self._tau_limits = self._torque_limits()
        self._solver = ClarabelSolver()
        self._build_programs()

    @property
    def has_closed_form(self) -> bool:
        return self._null is not None

    def solve(self, u_P) -> np.ndarray:
        return self.solve_closed_form(u_P) if self.has_closed_form else self.solve_qp(u_P)

    def wrench(self, f) -> np.ndarray:
        """u_P = B_P f."""
        return self.B @ f

    def wrench_floats(self, f) -> tuple[float, float, float]:
        """(Fx, Fy, tau_z) = B_P f in Python floats, for a sequence f of N floats."""
        (x, y, t) = self._B_rows
        return sum(map(operator.mul, x, f)), sum(map(operator.mul, y, f)), sum(map(operator.mul, t, f))

    # Closed form: f = B^+ u + alpha n, n > 0 the null vector, alpha the smallest value with
    # all thrusts >= f_min (minimum total thrust, since sum(n) > 0). With P_i = (B^+ u)_i / n_i,
    # u is feasible iff lo <= hi, lo = max_i (f_min/n_i - P_i), hi = min_i (f_max/n_i - P_i),
    # and then f_i = n_i (P_i + lo). Written out for four thrusters in Python floats.
    def _scaled(self, fx, fy, tz):
        (a0, b0, c0), (a1, b1, c1), (a2, b2, c2), (a3, b3, c3) = self._Q
        return (
            a0 * fx + b0 * fy + c0 * tz,
            a1 * fx + b1 * fy + c1 * tz,
            a2 * fx + b2 * fy + c2 * tz,
            a3 * fx + b3 * fy + c3 * tz,
        )

    def _largest_scale(self, P, R) -> float:
        """The largest s in [0, 1] with u0 + s w feasible, for P = B^+ u0 / n (u0 feasible) and
        R = B^+ w / n: every pair (i, j) needs f_min/n_i - P_i - s R_i <= f_max/n_j - P_j - s R_j,
        i.e. s (R_j - R_i) <= U_j - L_i with U_j = f_max/n_j - P_j, L_i = f_min/n_i - P_i, and
        U_j - L_i >= 0; of each unordered pair, the orientation with R_j > R_i caps s."""
        L = [lo - p for lo, p in zip(self._low, P)]
        U = [hi - p for hi, p in zip(self._high, P)]
        tol = 1e-15 * (1.0 + max(map(abs, R)))
        s = 1.0
        for i, j in _PAIRS_OF_FOUR:
            h = R[j] - R[i]
            if h > tol:
                c = (U[j] - L[i]) / h
            elif h < -tol:
                c = (L[j] - U[i]) / h
            else:
                continue
            if c < s:
                s = c
        return s if s > 0.0 else 0.0

    def _torque_limits(self) -> tuple[float, float]:
        """[tau_low, tau_high]: the pure torques (0, 0, tau_z) that the thrusters can make
        (an interval containing 0), by the same exact ratios from zero towards a torque
        beyond any the thrusters make."""
        beyond = 2.0 * (float(np.abs(self.B[2]).sum()) * self.f_max + 1.0)
        zero = (0.0, 0.0, 0.0, 0.0)
        high = beyond * self._largest_scale(zero, self._scaled(0.0, 0.0, beyond))
        low = -beyond * self._largest_scale(zero, self._scaled(0.0, 0.0, -beyond))
        return low, high

    def closed_form_floats(self, fx: float, fy: float, tz: float) -> list[float]:
        """The closed-form thrusts (four Python floats) for u_P = [fx, fy, tz] (Python floats),
        with the documented priority when u_P is infeasible; no arrays allocated."""
        (l0, l1, l2, l3), (h0, h1, h2, h3) = self._low, self._high
        (a0, b0, c0), (a1, b1, c1), (a2, b2, c2), (a3, b3, c3) = self._Q
        P0, P1, P2, P3 = (
            a0 * fx + b0 * fy + c0 * tz,
            a1 * fx + b1 * fy + c1 * tz,
            a2 * fx + b2 * fy + c2 * tz,
            a3 * fx + b3 * fy + c3 * tz,
        )
        lo = max(l0 - P0, l1 - P1, l2 - P2, l3 - P3)
        if lo > min(h0 - P0, h1 - P1, h2 - P2, h3 - P3):
            # Infeasible: keep tau_z and scale the force down; if tau_z alone is infeasible,
            # the largest tau_z of its sign with no force.
            tau_low, tau_high = self._tau_limits
            if tz > tau_high or tz < tau_low:
                P0, P1, P2, P3 = self._scaled(0.0, 0.0, tau_high if tz > 0.0 else tau_low)
            else:
                T0, T1, T2, T3 = torque = self._scaled(0.0, 0.0, tz)
                s = self._largest_scale(torque, (P0 - T0, P1 - T1, P2 - T2, P3 - T3))
                P0, P1, P2, P3 = T0 + s * (P0 - T0), T1 + s * (P1 - T1), T2 + s * (P2 - T2), T3 + s * (P3 - T3)
            lo = max(l0 - P0, l1 - P1, l2 - P2, l3 - P3)
        n0, n1, n2, n3 = self._n
        f = [n0 * (P0 + lo), n1 * (P1 + lo), n2 * (P2 + lo), n3 * (P3 + lo)]
        f_min, f_max = self.f_min, self.f_max
        if min(f) < f_min or max(f) > f_max:  # only round-off is clipped
            f = [min(max(fi, f_min), f_max) for fi in f]
        return f

    def solve_closed_form(self, u_P) -> np.ndarray:
        if not self.has_closed_form:
            raise ValueError("the closed form needs four thrusters with a positive null vector")
        fx, fy, tz = np.asarray(u_P, dtype=float).ravel().tolist()
        return np.array(self.closed_form_floats(fx, fy, tz))

    # QP: min sum(f) + (eps/2)|f|^2 s.t. B f = u, f_min <= f <= f_max; when infeasible, LPs
    # find the largest scale s of B f = u0 + s w first.
    def _build_programs(self):
        n = self.num_thrusters
        qp = MathematicalProgram()
        f = qp.NewContinuousVariables(n, "f")
        qp.AddBoundingBoxConstraint(self.f_min, self.f_max, f)
        self._qp_eq = qp.AddLinearEqualityConstraint(self.B, np.zeros(3), f).evaluator()
        eps = self.QP_REGULARIZATION / (self.f_max - self.f_min)
        qp.AddQuadraticCost(eps * np.eye(n), np.ones(n), f, is_convex=True)
        self._qp, self._qp_f = qp, f
        lp = MathematicalProgram()
        f = lp.NewContinuousVariables(n, "f")
        s = lp.NewContinuousVariables(1, "s")
        lp.AddBoundingBoxConstraint(self.f_min, self.f_max, f)
        lp.AddBoundingBoxConstraint(0.0, 1.0, s)
        self._lp_eq = lp.AddLinearEqualityConstraint(
            np.hstack((self.B, np.zeros((3, 1)))), np.zeros(3), np.concatenate((f, s))
        ).evaluator()
        lp.AddLinearCost([-1.0], s)
        self._lp, self._lp_f, self._lp_s = lp, f, s

    def _qp_solve(self, u_P):
        self._qp_eq.UpdateCoefficients(self.B, u_P)
        result = self._solver.Solve(self._qp)
        return result.GetSolution(self._qp_f) if result.is_success() else None

    def _largest_scale_lp(self, u0, w):
        self._lp_eq.UpdateCoefficients(np.hstack((self.B, -w[:, None])), u0)
        result = self._solver.Solve(self._lp)
        if not result.is_success():
            return 0.0, None
        return float(result.GetSolution(self._lp_s)[0]), result.GetSolution(self._lp_f)

    def solve_qp(self, u_P) -> np.ndarray:
        u_P = np.asarray(u_P, dtype=float)
        f = self._qp_solve(u_P)
        if f is None:
            torque = np.array([0.0, 0.0, u_P[2]])
            force = np.array([u_P[0], u_P[1], 0.0])
            sigma, f_lp = self._largest_scale_lp(np.zeros(3), torque)
            if sigma < 1.0 - self.SCALE_BACKOFF:
                u0, w, s = np.zeros(3), torque, sigma
            else:
                u0, w = torque, force
                s, f_lp = self._largest_scale_lp(torque, force)
            f = self._qp_solve(u0 + s * (1.0 - self.SCALE_BACKOFF) * w)
            if f is None:
                f = f_lp if f_lp is not None else np.full(self.num_thrusters, self.f_min)
        return np.clip(f, self.f_min, self.f_max)

    def linear_map(self, f) -> np.ndarray:
        """P (N x 3) with B P = I that keeps the thrusts of `f` at a limit fixed: the local
        derivative df/du_P of the exact allocation (AutoDiffXd)."""
        if self.has_closed_form:
            f_p = self.B_pinv @ self.B @ f
            i = int(np.argmax((self.f_min - f_p) / self._null))
            # f = B^+ u + n (f_min - (B^+ u)_i) / n_i
            return self.B_pinv - np.outer(self._null, self.B_pinv[i]) / self._null[i]
        tol = 1e-6 * (self.f_max - self.f_min)
        free = (f > self.f_min + tol) & (f < self.f_max - tol)
        P = np.zeros((self.num_thrusters, 3))
        if np.linalg.matrix_rank(self.B[:, free]) == 3:
            P[free] = np.linalg.pinv(self.B[:, free])
            return P
        return self.B_pinv


def _planar_selection(mechanism) -> np.ndarray:
    """E (3 x n_u): the planar wrench [Fx, Fy, tau_z] = E u of the mechanism's components."""
    E = np.zeros((3, mechanism.num_outputs))
    for j, component in enumerate(mechanism.wrench_components):
        E[_PLANAR_INDEX[component], j] = 1.0
    return E


@dataclasses.dataclass(frozen=True)
class YawMap:
    """R_PC = Rz(offset + sign * q[position]) (position None: R_PC = Rz(offset), constant):
    the closed form of the rotation from the wrench frame C to the platform frame P, with the
    joint between them by name (None when they are welded)."""

    joint: str | None
    position: int | None
    offset: float  # [rad]
    sign: float  # +1 or -1

    def angle(self, q) -> float:
        return self.offset if self.position is None else self.offset + self.sign * float(q[self.position])


def _yaw_joint(plant, body_P, body_C):
    """(True, joint or None) when the only joint with positions between C's body and P
    (walking inboard from P) is one joint with one position, or there is none; else (False, None)."""
    inboard = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        inboard[joint.child_body().index()] = joint
    movable, body = [], body_P
    while body.index() != body_C.index():
        joint = inboard.get(body.index())
        if joint is None:  # reached the world: C is not inboard of P
            return False, None
        if joint.num_positions() > 0:
            movable.append(joint)
        body = joint.parent_body()
    if len(movable) > 1 or (movable and movable[0].num_positions() != 1):
        return False, None
    return True, (movable[0] if movable else None)


def find_yaw_map(plant, *, samples: int = 8, tol: float = 1e-12) -> YawMap | None:
    """The closed form R_PC of `plant` (a float MultibodyPlant with PLATFORM_BODY and
    WRENCH_FRAME), fitted at two positions of the joint between C and P and verified against
    the plant's kinematics (the full 3 x 3 rotation) at `samples` random positions of all joints;
    None when R_PC is not a rotation about z by at most one joint (then use the plant)."""
    frame_P = plant.GetBodyByName(PLATFORM_BODY).body_frame()
    frame_C = plant.GetFrameByName(WRENCH_FRAME)
    ok, joint = _yaw_joint(plant, frame_P.body(), frame_C.body())
    if not ok:
        return None
    context = plant.CreateDefaultContext()
    q0 = plant.GetPositions(context).copy()

    def R_PC(q):
        plant.SetPositions(context, q)
        return plant.CalcRelativeRotationMatrix(context, frame_P, frame_C).matrix()

    def angle(R):
        return math.atan2(R[1, 0], R[0, 0])

    position = None if joint is None else joint.position_start()
    offset, sign = angle(R_PC(q0)), 1.0
    if position is not None:
        q0[position] = 0.0
        offset = angle(R_PC(q0))
        q0[position] = 0.5
        sign = 1.0 if math.sin(angle(R_PC(q0)) - offset) > 0.0 else -1.0
    yaw = YawMap(joint=None if joint is None else joint.name(), position=position, offset=offset, sign=sign)
    rng = np.random.default_rng(0)
    for _ in range(samples):
        q = rng.uniform(-math.pi, math.pi, plant.num_positions())
        a = yaw.angle(q)
        Rz = RotationMatrix.MakeZRotation(a).matrix()
        if np.abs(R_PC(q) - Rz).max() > tol:
            return None
    return yaw


@TemplateSystem.define("ThrustAllocation_", T_list=(float, AutoDiffXd))
def ThrustAllocation_(T):
    class Impl(LeafSystem_[T]):
        """The thrust commands for the wrench u (frame C) at the yaw of `state`.

        Input ports: `wrench` u (n_u, frame C), `state` (q, v) of the plant the controller
        acts on, `thrust` (N) the realized thrusts. Output ports: `thrust_command` (N, from
        `wrench` and `state`) and `u_realized` (n_u, frame C: the wrench of `thrust`, from
        `thrust` and `state`). R_PC comes from the mechanism's nominal plant, by frame name.
        For AutoDiffXd the derivative is that of the exact allocation (ThrustAllocator.linear_map).

        The flight controller's mixer (`PflController(..., thrusters=)`) calls this class's
        `CalcThrustCommand` in its own update, outside any diagram.
        """

        def _construct(self, mechanism_name: str, config: ThrustersConfig, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._mechanism_name = mechanism_name
            self._config = config = copy.deepcopy(config)
            mechanism = get_mechanism(mechanism_name)
            plant = make_plant(mechanism)
            self._plant = plant if T is float else plant.ToAutoDiffXd()
            self._plant_context = self._plant.CreateDefaultContext()
            self._frame_P = self._plant.GetBodyByName(PLATFORM_BODY).body_frame()
            self._frame_C = self._plant.GetFrameByName(WRENCH_FRAME)
            self._allocator = ThrustAllocator(config)
            self._E = _planar_selection(mechanism)
            # The float path: R_PC in closed form (None: from the plant), and the planar index
            # [Fx, Fy, tau_z] of each wrench component.
            self._yaw = find_yaw_map(plant) if T is float else None
            if self._yaw is not None and self._yaw.position is None:
                self._cos_sin_constant = (math.cos(self._yaw.offset), math.sin(self._yaw.offset))
            self._components = tuple(_PLANAR_INDEX[c] for c in mechanism.wrench_components)
            # The compiled float path (the closed form, [Fx, Fy, tau_z] in order, R_PC in closed
            # form), taken up after COMPILE_AFTER_CALLS calls or by `use_compiled_kernel`.
            self._compiled = None
            self._compile_countdown = (
                compiled.Countdown(COMPILE_AFTER_CALLS)
                if self._yaw is not None and self._allocator.has_closed_form and self._components == (0, 1, 2)
                else None
            )
            n, nu, N = self._plant.num_positions(), mechanism.num_outputs, config.count
            self._n = n
            self._wrench_port = self.DeclareVectorInputPort("wrench", nu)
            self._state_port = self.DeclareVectorInputPort("state", 2 * n)
            self._thrust_port = self.DeclareVectorInputPort("thrust", N)
            self._thrust_command_port = self.DeclareVectorOutputPort(
                "thrust_command",
                N,
                self._CalcThrustCommand,
                prerequisites_of_calc={self._wrench_port.ticket(), self._state_port.ticket()},
            )
            self._u_realized_port = self.DeclareVectorOutputPort(
                "u_realized",
                nu,
                self._CalcRealizedWrench,
                prerequisites_of_calc={self._thrust_port.ticket(), self._state_port.ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._mechanism_name, other._config, converter=converter)

        def get_wrench_input_port(self):
            return self._wrench_port

        def get_state_input_port(self):
            return self._state_port

        def get_thrust_input_port(self):
            return self._thrust_port

        def get_thrust_command_output_port(self):
            return self._thrust_command_port

        def get_u_realized_output_port(self):
            return self._u_realized_port

        def get_yaw_map(self) -> YawMap | None:
            """The closed form of R_PC that the float path uses (None: the plant's kinematics)."""
            return self._yaw

        def CalcR_PC_from_plant(self, q):
            """The 2 x 2 rotation of horizontal vectors from C to P at positions q, from the
            nominal plant's kinematics (frames by name): the reference of the closed form."""
            self._plant.SetPositions(self._plant_context, q)
            R = self._plant.CalcRelativeRotationMatrix(self._plant_context, self._frame_P, self._frame_C)
            return R.matrix()[:2, :2]

        def CalcR_PC(self, q):
            """The 2 x 2 rotation of horizontal vectors from C to P at positions q (float: the
            closed form `get_yaw_map` when there is one)."""
            if self._yaw is None:
                return self.CalcR_PC_from_plant(q)
            a = self._yaw.angle(q)
            c, s = math.cos(a), math.sin(a)
            return np.array([[c, -s], [s, c]])

        def _cos_sin_PC(self, x):
            """cos and sin of the angle of R_PC at the state x (float path; q leads x)."""
            yaw = self._yaw
            if yaw is None:
                R = self.CalcR_PC_from_plant(x[: self._n])
                return float(R[0, 0]), float(R[1, 0])
            if yaw.position is None:
                return self._cos_sin_constant
            a = yaw.offset + yaw.sign * x.item(yaw.position)
            return math.cos(a), math.sin(a)

        def _planar_floats(self, u):
            """[Fx, Fy, tau_z] (Python floats) of the wrench components u."""
            if self._components == (0, 1, 2):
                return u.tolist()
            w = [0.0, 0.0, 0.0]
            for k, value in zip(self._components, u.tolist()):
                w[k] = value
            return w

        def CalcThrustCommand(self, u, x, out=None):
            """The thrusts for u (frame C) at the state x. `out` (float only): a float array
            (num_thrusters,) to write them into and return, in place of a new one."""
            if out is not None and not (
                T is float
                and isinstance(out, np.ndarray)
                and out.shape == (self._allocator.num_thrusters,)
                and out.dtype == np.float64
                and out.flags.c_contiguous
            ):  # the compiled kernel writes into it unchecked
                raise ValueError(
                    f"ThrustAllocation.CalcThrustCommand: out must be a contiguous float64 array of "
                    f"shape ({self._allocator.num_thrusters},), on the float path only; got "
                    f"{getattr(out, 'dtype', type(out).__name__)} {getattr(out, 'shape', '')} for {T.__name__}"
                )
            if T is float:
                return self.CalcThrustCommandFloats(np.asarray(u, dtype=float), np.asarray(x, dtype=float), out)
            u3 = self._E @ u
            R_PC = self.CalcR_PC(x[: self._n])
            u_P = np.concatenate((R_PC @ u3[:2], u3[2:]))
            u_P_value = ExtractValue(u_P).ravel()
            f_value = self._allocator.solve(u_P_value)
            return f_value + self._allocator.linear_map(f_value) @ (u_P - u_P_value)

        def kernel_countdown(self):
            """The countdown to this allocation's kernel take-up (`compiled.Countdown`: its
            calls left), or None if it has taken it up or has none to take."""
            return self._compile_countdown

        def evaluates_compiled(self) -> bool:
            """True if the float path of the thrust command runs the compiled kernel (numba)
            (from the COMPILE_AFTER_CALLS-th call on, or after `use_compiled_kernel`)."""
            return self._compiled is not None

        def compiled_kernel_arguments(self) -> tuple | None:
            """What the compiled float path passes `closed_form_kernel` besides u and f: ((the yaw
            map's position or None, its offset, its sign), Q, low, high, n, tau_low, tau_high,
            f_min, f_max), for a caller that runs the kernel inside its own compiled call (the
            controller's sample kernel); None until the kernel is taken up."""
            if self._compiled is None:
                return None
            yaw = self._yaw
            return ((yaw.position, yaw.offset, yaw.sign), *self._compiled_args)

        def use_compiled_kernel(self) -> bool:
            """Takes up the compiled kernel now if this allocation can use one; True if it does."""
            if self._compile_countdown is not None:
                self._compile_countdown = None
                kernel = compiled_closed_form()
                if kernel is not None:
                    allocator = self._allocator
                    self._compiled_args = (
                        np.array(allocator._Q),
                        np.array(allocator._low),
                        np.array(allocator._high),
                        np.array(allocator._n),
                        *allocator._tau_limits,
                        allocator.f_min,
                        allocator.f_max,
                    )
                    self._compiled = kernel
            return self.evaluates_compiled()

        def CalcThrustCommandFloats(self, u, x, out=None):
            """CalcThrustCommand's float path (T float) for float64 arrays u and x, into `out`
            if given, none of them checked: for a caller that owns arrays of the right kind, as
            the controller's periodic update does (its own state's vectors, every sample)."""
            countdown = self._compile_countdown
            if countdown is not None and countdown.due():
                self.use_compiled_kernel()
            if self._compiled is not None:
                yaw = self._yaw
                angle = yaw.offset if yaw.position is None else yaw.offset + yaw.sign * x.item(yaw.position)
                f = np.empty(4) if out is None else out
                self._compiled(u, angle, *self._compiled_args, f)
                return f
            f = self._thrust_command_python(u, x)
            if out is None:
                return f
            out[:] = f
            return out

        def _thrust_command_python(self, u, x):
            c, s = self._cos_sin_PC(x)
            fx, fy, tz = u.tolist() if self._components == (0, 1, 2) else self._planar_floats(u)
            fx, fy = c * fx - s * fy, s * fx + c * fy  # R_PC [fx, fy]
            if self._allocator.has_closed_form:
                return np.array(self._allocator.closed_form_floats(fx, fy, tz))
            return self._allocator.solve_qp(np.array([fx, fy, tz]))

        def CalcRealizedWrench(self, f, x):
            """u (frame C) of the thrusts f at the state x."""
            if T is float:
                c, s = self._cos_sin_PC(np.asarray(x, dtype=float))
                fx, fy, tz = self._allocator.wrench_floats(np.asarray(f, dtype=float).tolist())
                w = [c * fx + s * fy, -s * fx + c * fy, tz]  # R_PC^T [fx, fy]
                return np.array(w if self._components == (0, 1, 2) else [w[k] for k in self._components])
            u_P = self._allocator.wrench(f)
            R_PC = self.CalcR_PC(x[: self._n])
            u3 = np.concatenate((R_PC.T @ u_P[:2], u_P[2:]))
            return self._E.T @ u3

        def _CalcThrustCommand(self, context, output):
            u, x = self._wrench_port.Eval(context), self._state_port.Eval(context)
            output.SetFromVector(self.CalcThrustCommandFloats(u, x) if T is float else self.CalcThrustCommand(u, x))

        def _CalcRealizedWrench(self, context, output):
            output.SetFromVector(
                self.CalcRealizedWrench(self._thrust_port.Eval(context), self._state_port.Eval(context))
            )

    return Impl


ThrustAllocation = ThrustAllocation_[None]


def realized_wrench(config: ThrustersConfig, mechanism_name: str, q, thrust) -> np.ndarray:
    """u_realized (K, n_u), frame C: the wrench of the thrusts `thrust` (K, count) at the
    positions `q` (K, n) of the mechanism's plant, as the `u_realized` port gives it, for logged
    samples at once (a study can log `thrust` and the state instead of the port)."""
    mechanism = get_mechanism(mechanism_name)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    thrust = np.atleast_2d(np.asarray(thrust, dtype=float))
    if thrust.shape[1:] != (config.count,) or q.shape[0] != thrust.shape[0]:
        raise ValueError(f"q has shape {q.shape} and thrust {thrust.shape}; need (K, n) and (K, {config.count})")
    plant = make_plant(mechanism)
    yaw = find_yaw_map(plant)
    if yaw is not None:
        a = np.full(len(q), yaw.offset) if yaw.position is None else yaw.offset + yaw.sign * q[:, yaw.position]
    else:
        context = plant.CreateDefaultContext()
        frame_P, frame_C = plant.GetBodyByName(PLATFORM_BODY).body_frame(), plant.GetFrameByName(WRENCH_FRAME)
        a = np.empty(len(q))
        for k, qk in enumerate(q):
            plant.SetPositions(context, qk)
            R = plant.CalcRelativeRotationMatrix(context, frame_P, frame_C).matrix()
            a[k] = math.atan2(R[1, 0], R[0, 0])
    u_P = thrust @ allocation_matrix(config).T  # (K, 3)
    c, s = np.cos(a), np.sin(a)
    u3 = np.column_stack((c * u_P[:, 0] + s * u_P[:, 1], -s * u_P[:, 0] + c * u_P[:, 1], u_P[:, 2]))
    return u3 @ _planar_selection(mechanism)


def electrical_power_coefficient(config: ThrustersConfig) -> float:
    """k with P = k T^(3/2): 1 / (FM sqrt(2 rho A) eta), A the rotor disk area."""
    A = math.pi * config.propeller_diameter**2 / 4.0
    return 1.0 / (config.figure_of_merit * math.sqrt(2.0 * config.air_density * A) * config.motor_efficiency)


def electrical_power(config: ThrustersConfig, thrust) -> np.ndarray:
    """P_i = k T_i^(3/2) [W] of each thrust T_i [N] (momentum theory, docs/thrusters.md).
    `thrust` has any shape (..., count); negative thrusts (round-off only: the limits keep
    T >= min_thrust >= 0) count as 0."""
    thrust = np.asarray(thrust, dtype=float)
    if thrust.ndim == 0 or thrust.shape[-1] != config.count:
        raise ValueError(f"thrust has shape {thrust.shape}; its last axis must be count = {config.count}")
    return electrical_power_coefficient(config) * np.maximum(thrust, 0.0) ** 1.5


def electrical_energy(config: ThrustersConfig, t, thrust) -> float:
    """The electrical energy [J] of the thrusts `thrust` (len(t), count) sampled at the times
    `t` [s]: the trapezoidal integral of the total power over t (0 for fewer than 2 samples)."""
    t = np.asarray(t, dtype=float)
    power = electrical_power(config, thrust)
    if t.ndim != 1 or power.shape != (len(t), config.count):
        raise ValueError(f"t has shape {t.shape} and thrust {power.shape}; need (K,) and (K, {config.count})")
    if len(t) < 2:
        return 0.0
    return float(np.trapezoid(power.sum(axis=1), t))


def propeller_infos(plant, config: ThrustersConfig) -> list[PropellerInfo]:
    """One Drake `PropellerInfo` per thruster: on the platform body at p_i, z along d_i, the
    moment ratio its spin direction times the drag-torque ratio."""
    platform = plant.GetBodyByName(PLATFORM_BODY)
    infos = []
    for d, p, spin in zip(thrust_axes_P(config), thruster_positions_P(config), config.spin_directions):
        X_PT = RigidTransform(RotationMatrix.MakeFromOneVector(d, 2), p)  # z_T = d_i
        infos.append(
            PropellerInfo(platform.index(), X_PT, thrust_ratio=1.0, moment_ratio=spin * config.drag_torque_ratio)
        )
    return infos


@dataclasses.dataclass(frozen=True)
class ThrusterMotorPorts:
    """The thrusters' motors and rotors as `AddThrusterMotors` added them to a builder."""

    thrust_command: InputPort  # [N] the held commands (the motor lag's input, or the limits' without a lag)
    thrust: OutputPort  # [N] per thruster, after lag and limits
    spatial_forces: OutputPort  # the rotors' forces and torques, for the plant's applied_spatial_force input
    body_poses: InputPort  # the rotors' (Propeller's) body poses input


def AddThrusterMotors(builder: DiagramBuilder, plant: MultibodyPlant, config: ThrustersConfig) -> ThrusterMotorPorts:
    """Adds what follows the allocation, all Drake C++ primitives, to `builder`: the motor lag
    (`motor_lag`, a FirstOrderLowPassFilter, unless time_constant is 0), the thrust limits
    (`thrust_limits`, Saturation) and the rotors (`propellers`, one Propeller with a PropellerInfo
    per thruster on the platform body of `plant`, which must be finalized). The caller feeds
    `thrust_command` held commands and connects `body_poses` and `spatial_forces`. The systems
    have these names, so one builder takes one set of thruster motors.

    The sampled closed loop adds them straight into its diagram, fed by the controller's mixer
    (`PflController(..., thrusters=)`), rather than as a nested block: the motor lag's states
    then sit one diagram level higher, which the integrator reaches faster at every stage
    (docs/performance.md)."""
    config.check(Checker("thrusters config"))
    N = config.count
    limits = builder.AddNamedSystem(
        "thrust_limits", Saturation(np.full(N, config.min_thrust), np.full(N, config.max_thrust))
    )
    command = limits.get_input_port()
    if config.has_motor_lag():
        lag = builder.AddNamedSystem("motor_lag", FirstOrderLowPassFilter(config.time_constant, N))
        builder.Connect(lag.get_output_port(), limits.get_input_port())
        command = lag.get_input_port()
    propellers = builder.AddNamedSystem("propellers", Propeller(propeller_infos(plant, config)))
    builder.Connect(limits.get_output_port(), propellers.get_command_input_port())
    return ThrusterMotorPorts(
        thrust_command=command,
        thrust=limits.get_output_port(),
        spatial_forces=propellers.get_spatial_forces_output_port(),
        body_poses=propellers.get_body_poses_input_port(),
    )


def MakeThrusters(plant, mechanism, config: ThrustersConfig, *, period: float | None = None):
    """A Diagram named `thrusters` that allocates as well: input ports `wrench` (u, frame C),
    `state` (of the plant the controller acts on), `body_poses` (the simulated plant's); output
    ports `spatial_forces`, `thrust`, `thrust_command` and `u_realized` (electrical power and
    energy: `electrical_power`, `electrical_energy` of the logged thrust). It is
    `thrust_allocation` (ThrustAllocation) in front of `AddThrusterMotors`. With `period`, the
    thrust commands are held (ZeroOrderHold) at that period: the allocation runs at the flight
    controller's rate instead of continuously, and `thrust_command` is the held command.

    The builder's continuous loop (`Linearize`) uses this block; its sampled loop allocates in
    the controller's update instead and adds `AddThrusterMotors` alone."""
    config.check(Checker("thrusters config"))
    builder = DiagramBuilder()
    allocation = builder.AddNamedSystem("thrust_allocation", ThrustAllocation(mechanism.name, config))
    builder.ExportInput(allocation.get_wrench_input_port(), "wrench")
    builder.ExportInput(allocation.get_state_input_port(), "state")
    command = allocation.get_thrust_command_output_port()
    if period is not None:
        # The command as the motors receive it: held with `period` (at t_k a logger still sees
        # sample k-1's command, as the allocation computed it in the updates of t_k-1; evaluating
        # the allocation in a publish at t_k instead would see the inputs before that instant's
        # unrestricted updates, e.g. the sensors' noise, not the ones the hold sampled).
        hold = builder.AddNamedSystem("thrust_command_hold", ZeroOrderHold(period, config.count))
        builder.Connect(command, hold.get_input_port())
        command = hold.get_output_port()
    motors = AddThrusterMotors(builder, plant, config)
    builder.Connect(command, motors.thrust_command)
    builder.Connect(motors.thrust, allocation.get_thrust_input_port())
    builder.ExportInput(motors.body_poses, "body_poses")
    builder.ExportOutput(motors.spatial_forces, "spatial_forces")
    builder.ExportOutput(motors.thrust, "thrust")
    builder.ExportOutput(command, "thrust_command")
    builder.ExportOutput(allocation.get_u_realized_output_port(), "u_realized")
    diagram = builder.Build()
    diagram.set_name(THRUSTERS)
    return diagram


@dataclasses.dataclass(frozen=True)
class ThrustersPorts:
    """Output ports of the thrusters block (AddThrusters)."""

    spatial_forces: OutputPort  # for the plant's applied_spatial_force input (or a multiplexer)
    thrust: OutputPort  # [N] per thruster, after lag and limits
    thrust_command: OutputPort  # [N] per thruster, the allocation's
    u_realized: OutputPort  # the planar wrench of `thrust`, frame C


def AddThrusters(
    builder,
    plant,
    config: ThrustersConfig,
    *,
    mechanism,
    wrench: OutputPort,
    state: OutputPort,
    period: float | None = None,
) -> ThrustersPorts:
    """Adds the `thrusters` diagram (MakeThrusters) to `builder`, fed by `wrench` (u, frame C)
    and `state` (the state the controller acts on), and connects `plant`'s body poses.
    The caller connects `spatial_forces` to the plant's applied-spatial-force input."""
    thrusters = builder.AddSystem(MakeThrusters(plant, mechanism, config, period=period))
    builder.Connect(wrench, thrusters.GetInputPort("wrench"))
    builder.Connect(state, thrusters.GetInputPort("state"))
    builder.Connect(plant.get_body_poses_output_port(), thrusters.GetInputPort("body_poses"))
    port = thrusters.GetOutputPort
    return ThrustersPorts(
        spatial_forces=port("spatial_forces"),
        thrust=port("thrust"),
        thrust_command=port("thrust_command"),
        u_realized=port("u_realized"),
    )
