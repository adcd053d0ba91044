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
The origins' velocities v_WBo = J_vBo(q) v and the Jacobians J_vBo come from `drag_kernel`
(drake_pfl/systems/chain_model.py): the poses and Jacobians of the joint chain that the
estimator's and the controller's chain model use, from the same table (welds, revolute and
prismatic joints: their fixed frames, axes and coordinate indices, read from the plant by joint:
`chain_table(plant, dynamics=False)`, which reads every joint of the plant: one joint of another
type anywhere, even off the way to platform and load, leaves the drag on the plant's Jacobians),
verified against the plant's own kinematics at construction and compiled (numba,
drake_pfl/systems/compiled.py; about 1.5 us of arithmetic). Until it is taken up (after
COMPILE_AFTER_CALLS calls of a process's first drag, at once by its later ones), without numba,
and for a chain with any other joint or one that does not verify, the plant evaluates the drag
itself: its Jacobians on a private context (slower: docs/performance.md; the same tau to round-off,
~1e-16 relative).

With `WindConfig.drag_update: sampled` the builder holds the drag over each controller period
(a ZeroOrderHold at controller.rate_hz): one Python evaluation per period instead of three per
integration step, at a small deviation from the exact drag. docs/performance.md has the figures.
"""

import dataclasses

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
from drake_pfl.systems.chain_model import chain_table, compiled_drag_kernel, drag_kernel, loaded_drag_kernel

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


# Calls of the plant's path before a drag takes up the compiled kernel
# (drake_pfl/systems/compiled.py).
COMPILE_AFTER_CALLS = compiled.COMPILE_AFTER_CALLS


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
        # The chain's table and the drag's (per body: its link, 1/2 rho CdA), for `drag_kernel`.
        table = chain_table(plant, dynamics=False)
        self._chain = self._drag = None
        if table is not None:
            self._chain, row_of = table
            self._drag = np.array(
                [[row_of[b.index()], self._half_rho * area] for b, area in zip(self._bodies, self._areas)]
            )
        self._kinematics = np.zeros((len(self._bodies), 3 + 3 * self._nv))
        if self._chain is not None and not self._chain_matches_plant():
            self._chain = None
        # The compiled kernel at once if this process has it already (an earlier drag took it
        # up: nothing left to pay), else after COMPILE_AFTER_CALLS calls.
        self._compiled = None if self._chain is None else loaded_drag_kernel()
        waits = self._chain is not None and self._compiled is None
        self._compile_countdown = compiled.Countdown(COMPILE_AFTER_CALLS) if waits else None
        self._input = self.DeclareVectorInputPort("state_and_wind", self._nq + self._nv + 3)
        self.DeclareVectorOutputPort("generalized_forces", self._nv, self._CalcGeneralizedForces)

    def drag_force(self, relative_velocity, drag_area):
        """F = 1/2 rho CdA |w - v| (w - v)."""
        return self._half_rho * drag_area * np.linalg.norm(relative_velocity) * relative_velocity

    def uses_chain_kernel(self) -> bool:
        """True if the drag is evaluated by `drag_kernel` (its chain verified), False if by the
        plant's own Jacobians."""
        return self._chain is not None

    def kernel_countdown(self):
        """The countdown to this drag's kernel take-up (`compiled.Countdown`: its calls left,
        three per RK3 step), or None if it has taken it up or has none to take."""
        return self._compile_countdown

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
        drag_kernel(np.concatenate((x, np.zeros(3))), self._chain, self._drag, kinematics, np.zeros(self._nv))
        return kinematics[:, :3].copy(), kinematics[:, 3:].reshape(-1, 3, self._nv)

    def generalized_forces(self, x, w) -> np.ndarray:
        """tau (nv) at the state x = (q, v) in the wind w_W, by the path the output evaluates:
        the compiled kernel, else the plant's Jacobians (`plant_generalized_forces`)."""
        tau = np.zeros(self._nv)
        self._evaluate(np.concatenate((np.asarray(x, float), np.asarray(w, float))), tau)
        return tau

    def kernel_generalized_forces(self, x, w) -> np.ndarray:
        """tau by `drag_kernel` run in Python (the compiled kernel's operations in the same
        order: the same floats; about 0.5 ms a call, for tests)."""
        if self._chain is None:
            raise RuntimeError("this drag has no verified chain; it evaluates the plant's Jacobians")
        tau = np.zeros(self._nv)
        u = np.concatenate((np.asarray(x, float), np.asarray(w, float)))
        drag_kernel(u, self._chain, self._drag, np.zeros_like(self._kinematics), tau)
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
            self._compiled(u, self._chain, self._drag, self._kinematics, tau)
        else:
            nx = self._nq + self._nv
            tau[:] = self.plant_generalized_forces(u[:nx], u[nx:])

    def _CalcGeneralizedForces(self, context, output):
        if self._compiled is not None:  # the common case, with the fewest calls
            self._compiled(
                self._input.Eval(context), self._chain, self._drag, self._kinematics, output.get_mutable_value()
            )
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
    joins the inputs for `DragForces` (`forces`): one input evaluation per call.
    `FORCES`: the class of that leaf (a subclass of DragForces; benchmarks/wind.py puts a floor
    with no arithmetic in the same structure)."""

    FORCES = DragForces

    def __init__(self, plant, config: WindConfig):
        super().__init__()
        builder = DiagramBuilder()
        nx = plant.num_positions() + plant.num_velocities()
        inputs = builder.AddNamedSystem("state_and_wind", Multiplexer([nx, 3]))
        self._forces = builder.AddNamedSystem("drag_forces", self.FORCES(plant, config))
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
