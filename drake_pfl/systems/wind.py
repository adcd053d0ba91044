"""Wind and aerodynamic drag.

`MakeWindSource` is the wind velocity w_W(t) in the world frame: windows of constant wind
(a zero-order-hold `TrajectorySource`) plus, optionally, Dryden turbulence: per axis a
seeded unit Gaussian `RandomSource` through the first-order Dryden filter
H(s) = sigma sqrt(2 tau) / (1 + tau s), tau = L / V (a Drake `LinearSystem`), whose
output has standard deviation sigma and the Dryden spectrum
Phi(w) = sigma^2 (2 L / (pi V)) / (1 + (L w / V)^2) (one-sided).

`AerodynamicDrag` is quadratic drag F_B = 1/2 rho CdA |w - v_WBo| (w - v_WBo) at the platform's
and the load's body origins Bo (world frame), given to the plant as the generalized forces
tau = sum_B J_vBo(q)^T F_B (its applied-generalized-force input): the same physics as these
forces applied at Bo as spatial forces, without the plant's list of body velocities and a list of
spatial forces per derivative evaluation. It is a small Diagram: a Multiplexer (C++) joining the
plant's state and the wind into `DragForces`, so that the Python callback evaluates one input.
The origins' velocities v_WBo = J_vBo(q) v and the Jacobians J_vBo come from `_drag_kernel`, the
serial chain from the world to each body (welds, revolute and prismatic joints: their fixed
frames, axes and coordinate indices, read from the plant by joint: `drag_chain`), verified
against the plant's own kinematics at construction and compiled (numba,
drake_pfl/systems/compiled.py; about 1 us of arithmetic). Until it is taken up (after
COMPILE_AFTER_CALLS calls of a process's first drag, at once by its later ones), without numba,
and for a chain with any other joint or one that does not verify, the plant evaluates the drag
itself: its Jacobians on a private context (slower: docs/performance.md; the same tau to round-off,
~1e-16 relative).

With `WindConfig.drag_update: sampled` the builder holds the drag over each controller period
(a ZeroOrderHold at controller.rate_hz): one Python evaluation per period instead of three per
integration step, at a small deviation from the exact drag. docs/performance.md has the figures.
"""

import dataclasses
import math

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    LinearSystem,
    Multiplexer,
    RandomSource,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from drake_pfl.checks import Checker
from drake_pfl.model import LOAD_BODY, PLATFORM_BODY
from drake_pfl.systems import compiled

AIR_DENSITY = 1.225  # [kg/m^3], sea level, 15 C
MAX_WIND_SPEED = 100.0  # [m/s]: beyond any storm this machine would fly in
DRAG_UPDATES = ("continuous", "sampled")  # WindConfig.drag_update


@dataclasses.dataclass(kw_only=True)
class WindWindow:
    start: float = 0.0  # [s]
    end: float = 0.0  # [s]
    velocity: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m/s], world

    def check(self, c: Checker) -> None:
        c.vector("velocity", self.velocity, 3, low=-MAX_WIND_SPEED, high=MAX_WIND_SPEED, what="a world vector")
        c.number("start", self.start, low=0.0)
        c.number("end", self.end)
        c.require("", self.start < self.end, f"needs 0 <= start < end, got start {self.start}, end {self.end}")


@dataclasses.dataclass(kw_only=True)
class Turbulence:
    """Dryden turbulence per world axis."""

    sigma: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])  # [m/s]
    length_scale: float = 50.0  # L [m] (low altitude)
    airspeed: float = 5.0  # V [m/s] used in the filter
    sample_period: float = 0.01  # [s] of the driving white noise

    def check(self, c: Checker) -> None:
        c.vector("sigma", self.sigma, 3, low=0.0, high=MAX_WIND_SPEED, what="one per world axis")
        c.positive("length_scale", self.length_scale, unit=" m")
        c.positive("airspeed", self.airspeed, unit=" m/s")
        c.number("sample_period", self.sample_period, low=1e-5, high=1.0, unit=" s")


@dataclasses.dataclass(kw_only=True)
class WindConfig:
    windows: list[WindWindow] = dataclasses.field(default_factory=list)
    turbulence: Turbulence | None = None
    # Drag area Cd A [m^2]: a platform frame with four 15-inch propellers seen side-on
    # (about 0.15 m^2 at Cd 1.0), and the 16 cm boxed load (0.0256 m^2 at Cd 1.05).
    platform_drag_area: float = 0.15
    load_drag_area: float = 0.027
    air_density: float = AIR_DENSITY
    # When the drag is evaluated (DRAG_UPDATES): "continuous" at every derivative evaluation
    # (exact), or "sampled", held over each controller period (a ZeroOrderHold at
    # controller.rate_hz: faster, and off by a little, docs/performance.md).
    drag_update: str = "continuous"

    def is_calm(self) -> bool:
        return not self.windows and self.turbulence is None

    def check(self, c: Checker) -> None:
        for i, window in enumerate(self.windows):
            window.check(c.at(f"windows[{i}]"))
        if self.turbulence is not None:
            self.turbulence.check(c.at("turbulence"))
        c.nonnegative("platform_drag_area", self.platform_drag_area, high=100.0, unit=" m^2")
        c.nonnegative("load_drag_area", self.load_drag_area, high=100.0, unit=" m^2")
        c.positive("air_density", self.air_density, high=10.0, unit=" kg/m^3")
        c.choice("drag_update", self.drag_update, DRAG_UPDATES)


def wind_at(config: WindConfig, t) -> np.ndarray:
    """The windows' wind at times t, (len(t), 3) (turbulence excluded)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = np.zeros((len(t), 3))
    for window in config.windows:
        inside = (t >= window.start) & (t < window.end)
        w[inside] += window.velocity
    return w


def MakeWindSource(config: WindConfig, duration: float):
    """A Diagram named `wind` with output port `wind_velocity_W` (3)."""
    builder = DiagramBuilder()
    terms = []
    if config.windows:
        edges = sorted({0.0, duration + 1.0} | {w.start for w in config.windows} | {w.end for w in config.windows})
        edges = np.array([e for e in edges if 0.0 <= e <= duration + 1.0])
        values = wind_at(config, edges).T  # value from each edge until the next
        steps = builder.AddNamedSystem(
            "wind_windows", TrajectorySource(PiecewisePolynomial.ZeroOrderHold(edges, values))
        )
        terms.append(steps.get_output_port())
    if config.turbulence is not None:
        tb = config.turbulence
        tau = tb.length_scale / tb.airspeed
        # x' = -x / tau + sigma sqrt(2 / tau) n(t), n unit-density white noise: a unit
        # Gaussian sample held for `sample_period` has density sample_period.
        gain = np.asarray(tb.sigma, float) * np.sqrt(2.0 / tau) / np.sqrt(tb.sample_period)
        white = builder.AddNamedSystem(
            "turbulence_noise", RandomSource(RandomDistribution.kGaussian, 3, tb.sample_period)
        )
        filt = builder.AddNamedSystem(
            "dryden_filter",
            LinearSystem(A=-np.eye(3) / tau, B=np.diag(gain), C=np.eye(3), D=np.zeros((3, 3))),
        )
        builder.Connect(white.get_output_port(), filt.get_input_port())
        terms.append(filt.get_output_port())
    if not terms:
        terms.append(builder.AddNamedSystem("calm", ConstantVectorSource(np.zeros(3))).get_output_port())
    if len(terms) == 1:
        builder.ExportOutput(terms[0], "wind_velocity_W")
    else:
        add = builder.AddNamedSystem("wind_sum", Adder(len(terms), 3))
        for i, port in enumerate(terms):
            builder.Connect(port, add.get_input_port(i))
        builder.ExportOutput(add.get_output_port(), "wind_velocity_W")
    diagram = builder.Build()
    diagram.set_name("wind")
    return diagram


# The chain table of `_drag_kernel`: one row per link (row 0 the world), float64 columns
# (indices held as floats: exact):
_PARENT, _KIND, _Q, _V = 0, 1, 2, 3  # the parent link, the joint's kind, its indices in q and v
_X_PF = 4  # 12 columns: R_PF row-major, then p_PF (a weld's whole X_PB)
_X_MB = 16  # 12 columns: R_MB row-major, then p_MB (X_MB = X_BM^-1)
_AXIS = 28  # 3 columns: the joint's axis in F (and M)
_DRAG = 31  # 1/2 rho CdA of the link's body (0 without drag)
_SLOT = 32  # the body's row in the kernel's output rows (-1 without drag)
_COLUMNS = 33
_FIXED, _REVOLUTE, _PRISMATIC = 0, 1, 2  # the _KIND column
_JOINT_KINDS = {"weld": _FIXED, "revolute": _REVOLUTE, "prismatic": _PRISMATIC}


def _drag_kernel(u, chain, kinematics, tau):  # pragma: no cover (compiled)
    """tau = sum_B J_vBo^T F_B, F_B = c_B |w - v_WBo| (w - v_WBo), v_WBo = J_vBo v, for
    u = (q, v, w_W) and the chain table `chain` (see _PARENT ..); writes tau (nv) and, per drag
    body (row _SLOT of `kinematics`, 3 + 3 nv), p_WBo and then J_vBo row-major.

    Link k is the body B after its joint: X_WB = X_WP X_PF X_FM(q) X_MB, X_FM a rotation about
    the axis by q (revolute) or a translation along it by q (prismatic); the joint's column in
    J_vBo is a_W x (p_WBo - p_WMo) (revolute) or a_W (prismatic), a_W its axis in W. Plain loops:
    the same function runs compiled (numba) and in Python, to the same floats."""
    n = chain.shape[0]
    nv = tau.shape[0]
    nq = u.shape[0] - 3 - nv
    R = np.zeros((n, 3, 3))  # R_WB of each link
    p = np.zeros((n, 3))  # p_WBo
    a = np.zeros((n, 3))  # the joint's axis in W
    o = np.zeros((n, 3))  # p_WMo, the origin of the joint's frame M
    R_WF = np.empty((3, 3))
    p_WF = np.empty(3)
    R_FM = np.empty((3, 3))
    R_WM = np.empty((3, 3))
    for i in range(3):
        R[0, i, i] = 1.0
    for k in range(1, n):
        parent, kind = int(chain[k, _PARENT]), int(chain[k, _KIND])
        for i in range(3):
            for j in range(3):
                R_WF[i, j] = (
                    R[parent, i, 0] * chain[k, _X_PF + j]
                    + R[parent, i, 1] * chain[k, _X_PF + 3 + j]
                    + R[parent, i, 2] * chain[k, _X_PF + 6 + j]
                )
            p_WF[i] = p[parent, i] + (
                R[parent, i, 0] * chain[k, _X_PF + 9]
                + R[parent, i, 1] * chain[k, _X_PF + 10]
                + R[parent, i, 2] * chain[k, _X_PF + 11]
            )
        if kind == _FIXED:
            for i in range(3):
                p[k, i] = p_WF[i]
                for j in range(3):
                    R[k, i, j] = R_WF[i, j]
            continue
        ux, uy, uz = chain[k, _AXIS], chain[k, _AXIS + 1], chain[k, _AXIS + 2]
        qk = u[int(chain[k, _Q])]
        for i in range(3):
            a[k, i] = R_WF[i, 0] * ux + R_WF[i, 1] * uy + R_WF[i, 2] * uz
        if kind == _REVOLUTE:
            c, s = math.cos(qk), math.sin(qk)
            t = 1.0 - c
            R_FM[0, 0], R_FM[0, 1], R_FM[0, 2] = t * ux * ux + c, t * ux * uy - s * uz, t * ux * uz + s * uy
            R_FM[1, 0], R_FM[1, 1], R_FM[1, 2] = t * ux * uy + s * uz, t * uy * uy + c, t * uy * uz - s * ux
            R_FM[2, 0], R_FM[2, 1], R_FM[2, 2] = t * ux * uz - s * uy, t * uy * uz + s * ux, t * uz * uz + c
            for i in range(3):
                o[k, i] = p_WF[i]
                for j in range(3):
                    R_WM[i, j] = R_WF[i, 0] * R_FM[0, j] + R_WF[i, 1] * R_FM[1, j] + R_WF[i, 2] * R_FM[2, j]
        else:  # _PRISMATIC
            for i in range(3):
                o[k, i] = p_WF[i] + a[k, i] * qk
                for j in range(3):
                    R_WM[i, j] = R_WF[i, j]
        for i in range(3):
            for j in range(3):
                R[k, i, j] = (
                    R_WM[i, 0] * chain[k, _X_MB + j]
                    + R_WM[i, 1] * chain[k, _X_MB + 3 + j]
                    + R_WM[i, 2] * chain[k, _X_MB + 6 + j]
                )
            p[k, i] = o[k, i] + (
                R_WM[i, 0] * chain[k, _X_MB + 9] + R_WM[i, 1] * chain[k, _X_MB + 10] + R_WM[i, 2] * chain[k, _X_MB + 11]
            )
    for j in range(nv):
        tau[j] = 0.0
    for body in range(n):
        slot = int(chain[body, _SLOT])
        if slot < 0:
            continue
        J = kinematics[slot]  # p_WBo, then J_vBo row-major
        for i in range(3):
            J[i] = p[body, i]
        for i in range(3 * nv):
            J[3 + i] = 0.0
        k = body
        while k > 0:
            kind, col = int(chain[k, _KIND]), int(chain[k, _V])
            if kind == _REVOLUTE:
                rx, ry, rz = p[body, 0] - o[k, 0], p[body, 1] - o[k, 1], p[body, 2] - o[k, 2]
                J[3 + col] = a[k, 1] * rz - a[k, 2] * ry
                J[3 + nv + col] = a[k, 2] * rx - a[k, 0] * rz
                J[3 + 2 * nv + col] = a[k, 0] * ry - a[k, 1] * rx
            elif kind == _PRISMATIC:
                for i in range(3):
                    J[3 + i * nv + col] = a[k, i]
            k = int(chain[k, _PARENT])
        # The air's velocity relative to Bo, w - J v, and the drag F = c |w - v| (w - v).
        e0, e1, e2 = u[nq + nv], u[nq + nv + 1], u[nq + nv + 2]
        for j in range(nv):
            vj = u[nq + j]
            e0 -= J[3 + j] * vj
            e1 -= J[3 + nv + j] * vj
            e2 -= J[3 + 2 * nv + j] * vj
        f = chain[body, _DRAG] * math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        F0, F1, F2 = f * e0, f * e1, f * e2
        for j in range(nv):
            tau[j] += J[3 + j] * F0 + J[3 + nv + j] * F1 + J[3 + 2 * nv + j] * F2


_COMPILED = {}  # "drag": the compiled _drag_kernel, or None without numba
# Calls of the plant's path before a drag takes up the compiled kernel
# (drake_pfl/systems/compiled.py).
COMPILE_AFTER_CALLS = compiled.COMPILE_AFTER_CALLS


def _warm_up_drag():
    """A world and one revolute link that feels drag, of the kernel's argument types."""
    chain = np.zeros((2, _COLUMNS))
    chain[:, _X_PF : _X_PF + 9] = chain[:, _X_MB : _X_MB + 9] = np.eye(3).ravel()
    chain[:, _SLOT] = -1.0
    chain[1, [_KIND, _AXIS, _DRAG, _SLOT]] = _REVOLUTE, 1.0, 1.0, 0.0
    return np.zeros(5), chain, np.zeros((1, 6)), np.zeros(1)


def compiled_drag_kernel():
    """`_drag_kernel` compiled by numba (cached on disk), or None when numba is not installed or
    DRAKE_PFL_NO_NUMBA is set (then the drag stays on the plant's Jacobians)."""
    return compiled.compiled(
        _COMPILED,
        "drag",
        _drag_kernel,
        _warm_up_drag,
        what="AerodynamicDrag: the compiled kernel",
        fallback="the plant's Jacobians",
    )


def _row_of(X) -> np.ndarray:
    """[R row-major, p] (12) of a RigidTransform."""
    return np.concatenate((X.rotation().matrix().ravel(), X.translation()))


def drag_chain(plant, drag: dict) -> np.ndarray | None:
    """The kernel's chain table (see _PARENT ..) of the serial chains from the world to the
    bodies of `drag` ({Body: 1/2 rho CdA}, their slots in its order) in the finalized `plant`,
    read by joint: each joint's kind, its frames' fixed poses X_PF and X_BM, its axis and its
    position and velocity indices; None when a joint on the way is not a weld, a revolute or a
    prismatic joint."""
    inboard = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        inboard[joint.child_body().index()] = joint
    identity = _row_of(plant.world_body().body_frame().GetFixedPoseInBodyFrame())
    world = np.zeros(_COLUMNS)
    world[_X_PF : _X_PF + 12] = world[_X_MB : _X_MB + 12] = identity
    world[[_PARENT, _SLOT]] = -1.0
    rows, link_of = [world], {plant.world_body().index(): 0}

    def add(body_index):
        if body_index in link_of:
            return link_of[body_index]
        joint = inboard.get(body_index)
        if joint is None or joint.type_name() not in _JOINT_KINDS:
            return None
        parent = add(joint.parent_body().index())
        if parent is None:
            return None
        row = np.zeros(_COLUMNS)
        row[[_PARENT, _KIND, _SLOT]] = parent, _JOINT_KINDS[joint.type_name()], -1.0
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_MB = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse()
        if row[_KIND] == _FIXED:
            row[_X_PF : _X_PF + 12] = _row_of(X_PF.multiply(joint.X_FM()).multiply(X_MB))
            row[_X_MB : _X_MB + 12] = identity
        else:
            row[[_Q, _V]] = joint.position_start(), joint.velocity_start()
            row[_X_PF : _X_PF + 12], row[_X_MB : _X_MB + 12] = _row_of(X_PF), _row_of(X_MB)
            axis = joint.revolute_axis() if row[_KIND] == _REVOLUTE else joint.translation_axis()
            row[_AXIS : _AXIS + 3] = axis
        rows.append(row)
        link_of[body_index] = len(rows) - 1
        return link_of[body_index]

    for slot, (body, coefficient) in enumerate(drag.items()):
        link = add(body.index())
        if link is None:
            return None
        rows[link][[_DRAG, _SLOT]] = coefficient, slot
    return np.array(rows)


class DragForces(LeafSystem):
    """The drag's arithmetic: input port `state_and_wind` (the plant's (q, v), then w_W), output
    port `generalized_forces` (nv). Used inside `AerodynamicDrag`, which has the two inputs."""

    # Random states at which the chain is checked against the plant at construction, and the
    # largest difference allowed (positions in m, Jacobians in m per unit of v).
    VERIFY_STATES = 5
    VERIFY_TOLERANCE = 1e-12

    def __init__(self, plant, config: WindConfig):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._bodies = [plant.GetBodyByName(PLATFORM_BODY), plant.GetBodyByName(LOAD_BODY)]
        self._areas = (config.platform_drag_area, config.load_drag_area)
        self._half_rho = 0.5 * config.air_density
        self._nq, self._nv = plant.num_positions(), plant.num_velocities()
        self._chain = drag_chain(plant, {b: self._half_rho * area for b, area in zip(self._bodies, self._areas)})
        self._kinematics = np.zeros((len(self._bodies), 3 + 3 * self._nv))
        if self._chain is not None and not self._chain_matches_plant():
            self._chain = None
        # The compiled kernel at once if this process has it already (an earlier drag took it
        # up: nothing left to pay), else after COMPILE_AFTER_CALLS calls.
        self._compiled = None if self._chain is None else _COMPILED.get("drag")
        waits = self._chain is not None and self._compiled is None
        self._compile_countdown = compiled.Countdown(COMPILE_AFTER_CALLS) if waits else None
        self._input = self.DeclareVectorInputPort("state_and_wind", self._nq + self._nv + 3)
        self.DeclareVectorOutputPort("generalized_forces", self._nv, self._CalcGeneralizedForces)

    def drag_force(self, relative_velocity, drag_area):
        """F = 1/2 rho CdA |w - v| (w - v)."""
        return self._half_rho * drag_area * np.linalg.norm(relative_velocity) * relative_velocity

    def uses_chain_kernel(self) -> bool:
        """True if the drag is evaluated by `_drag_kernel` (its chain verified), False if by the
        plant's own Jacobians."""
        return self._chain is not None

    def evaluates_compiled(self) -> bool:
        """True if the kernel runs compiled (numba): from the COMPILE_AFTER_CALLS-th evaluation
        on, after `use_compiled_kernel`, or from the start once a drag of this process has."""
        return self._compiled is not None

    def use_compiled_kernel(self) -> bool:
        """Takes up the compiled kernel now if this drag has a chain and numba compiles it; True
        if it does."""
        if self._compile_countdown is not None:
            self._compile_countdown = None
            self._compiled = compiled_drag_kernel()
        return self.evaluates_compiled()

    def body_kinematics(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(p_WBo (2, 3), J_vBo (2, 3, nv)) of platform and load at the state x: from the chain
        (the kernel in Python), or from the plant without one."""
        x = np.asarray(x, float)
        if self._chain is None:
            self._plant.SetPositionsAndVelocities(self._plant_context, x)
            return self._plant_kinematics()
        kinematics = np.zeros_like(self._kinematics)
        _drag_kernel(np.concatenate((x, np.zeros(3))), self._chain, kinematics, np.zeros(self._nv))
        return kinematics[:, :3].copy(), kinematics[:, 3:].reshape(-1, 3, self._nv)

    def generalized_forces(self, x, w) -> np.ndarray:
        """tau (nv) at the state x = (q, v) in the wind w_W, by the path the output evaluates:
        the compiled kernel, else the plant's Jacobians (`plant_generalized_forces`)."""
        tau = np.zeros(self._nv)
        self._evaluate(np.concatenate((np.asarray(x, float), np.asarray(w, float))), tau)
        return tau

    def kernel_generalized_forces(self, x, w) -> np.ndarray:
        """tau by `_drag_kernel` run in Python (the compiled kernel's operations in the same
        order: the same floats; about 0.5 ms a call, for tests)."""
        if self._chain is None:
            raise RuntimeError("this drag has no verified chain; it evaluates the plant's Jacobians")
        tau = np.zeros(self._nv)
        u = np.concatenate((np.asarray(x, float), np.asarray(w, float)))
        _drag_kernel(u, self._chain, np.zeros_like(self._kinematics), tau)
        return tau

    def plant_generalized_forces(self, x, w) -> np.ndarray:
        """tau = sum_B J_vBo^T F_B from the plant's own Jacobians on a private context (the path
        without a compiled kernel; its cost is in docs/performance.md). A state or wind that is not
        finite gives a drag that is not finite (the plant refuses it as a divergence would show),
        not the plant's abort on a non-finite state."""
        x, w = np.asarray(x, float), np.asarray(w, float)
        if not (np.isfinite(x).all() and np.isfinite(w).all()):
            return np.full(self._nv, np.nan)
        self._plant.SetPositionsAndVelocities(self._plant_context, x)
        v = x[self._nq :]
        tau = np.zeros(self._nv)
        for J, area in zip(self._plant_kinematics()[1], self._areas):
            tau += J.T @ self.drag_force(w - J @ v, area)
        return tau

    def _evaluate(self, u, tau):
        """tau[:] = the drag at u = (q, v, w_W)."""
        countdown = self._compile_countdown
        if countdown is not None and countdown.due():
            self.use_compiled_kernel()
        if self._compiled is not None:
            self._compiled(u, self._chain, self._kinematics, tau)
        else:
            nx = self._nq + self._nv
            tau[:] = self.plant_generalized_forces(u[:nx], u[nx:])

    def _CalcGeneralizedForces(self, context, output):
        if self._compiled is not None:  # the common case, with the fewest calls
            self._compiled(self._input.Eval(context), self._chain, self._kinematics, output.get_mutable_value())
        else:
            self._evaluate(self._input.Eval(context), output.get_mutable_value())

    def _plant_kinematics(self):
        world = self._plant.world_frame()
        p = np.array([self._plant.EvalBodyPoseInWorld(self._plant_context, b).translation() for b in self._bodies])
        J = np.array(
            [
                self._plant.CalcJacobianTranslationalVelocity(
                    self._plant_context, JacobianWrtVariable.kV, b.body_frame(), np.zeros(3), world, world
                )
                for b in self._bodies
            ]
        )
        return p, J

    def _chain_matches_plant(self) -> bool:
        """The chain's body origins and Jacobians equal the plant's at VERIFY_STATES random
        states (seeded) to VERIFY_TOLERANCE."""
        rng = np.random.default_rng(0)
        for _ in range(self.VERIFY_STATES):
            x = rng.uniform(-2.0, 2.0, self._nq + self._nv)
            p_chain, J_chain = self.body_kinematics(x)
            self._plant.SetPositionsAndVelocities(self._plant_context, x)
            p, J = self._plant_kinematics()
            if max(np.abs(p_chain - p).max(), np.abs(J_chain - J).max()) > self.VERIFY_TOLERANCE:
                return False
        return True


class AerodynamicDrag(Diagram):
    """Input ports `state` (the plant's (q, v)) and `wind_velocity_W` (3); output port
    `generalized_forces` (nv): the drag on platform and load as tau = sum_B J_vBo^T F_B, for the
    plant's applied-generalized-force input (see the module's docstring). A Multiplexer (C++)
    joins the inputs for `DragForces` (`forces`): one input evaluation per call."""

    def __init__(self, plant, config: WindConfig):
        super().__init__()
        builder = DiagramBuilder()
        nx = plant.num_positions() + plant.num_velocities()
        inputs = builder.AddNamedSystem("state_and_wind", Multiplexer([nx, 3]))
        self._forces = builder.AddNamedSystem("drag_forces", DragForces(plant, config))
        builder.Connect(inputs.get_output_port(), self._forces.get_input_port())
        self._state = builder.ExportInput(inputs.get_input_port(0), "state")
        self._wind = builder.ExportInput(inputs.get_input_port(1), "wind_velocity_W")
        self._output = builder.ExportOutput(self._forces.get_output_port(), "generalized_forces")
        builder.BuildInto(self)

    @property
    def forces(self) -> DragForces:
        return self._forces

    def get_state_input_port(self):
        return self.get_input_port(self._state)

    def get_wind_input_port(self):
        return self.get_input_port(self._wind)

    def get_generalized_forces_output_port(self):
        return self.get_output_port(self._output)

    def uses_chain_kernel(self) -> bool:
        return self._forces.uses_chain_kernel()

    def evaluates_compiled(self) -> bool:
        return self._forces.evaluates_compiled()

    def use_compiled_kernel(self) -> bool:
        return self._forces.use_compiled_kernel()

    def generalized_forces(self, x, w) -> np.ndarray:
        return self._forces.generalized_forces(x, w)
