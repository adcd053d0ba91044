"""StateEstimator: a discrete extended Kalman filter of (q, v) from the onboard IMUs.

It sees only the sensors' readings and the commanded wrench, never the true state. Its
model is the controller's: the nominal URDF plant, the same actuation and the same
(noise-free) sensor systems, as one Drake diagram `model`; a copy of that diagram in
AutoDiffXd gives the Jacobians F = df/dx and H = dh/dx.

At each sample t_k (the controller rate), with the wrench u_{k-1} held over
[t_{k-1}, t_k) and the readings y_k taken at t_k (under that same wrench):

    predict   x̄ = x̂_{k-1} + T/2 (f(x̂_{k-1}) + f(x̂_{k-1} + T f(x̂_{k-1})))   (Heun)
              P̄ = F P F^T + Q,    F = I + T A,   A = d(xdot)/dx
    update    S = H P̄ H^T + R,   K = P̄ H^T S^-1,  x̂ = x̄ + K (y - h(x̄))
              P = (I - K H) P̄ (I - K H)^T + K R K^T                        (Joseph form)

A, H come from AutoDiffXd at x̄ every `jacobian_period` samples and are reused between
(the state estimate itself always uses the exact nonlinear f and h). Both f and h are
affine in u (accelerations are affine in the applied forces), so A(x, u) = A_0(x) +
sum_i u_i A_i(x) exactly: the refresh differentiates the model at u = 0 and at each unit
wrench, and every sample combines them with its own u. (The paper's initial wrench of
~2 kN makes the accelerometer Jacobians strongly u-dependent.) A reading that is not
finite, or a channel between its own samples, is left out of the update (and counted as
skipped when it was due); with no reading left the step is a prediction only.

The update's arithmetic (the prediction of P, the gain, the state update, the Joseph form) runs
compiled (numba, `_ekf_kernel`) in the common case, every channel due and finite, after
COMPILE_AFTER_SAMPLES samples (`use_compiled_kernel` at once; DRAKE_PFL_NO_NUMBA keeps numpy):
the same formulas as the numpy path, equal to it to rounding (S^-1 by elimination instead of
Eigen's inverse); any other case, or a result that is not finite, takes the numpy path.

With a `chain_model` (drake_pfl/systems/chain_model.py: the same model as one compiled function
of the plant's joint chain, its propellers and its IMUs, which the builder makes), the same take-up
also moves f and h onto it (about 6 us a call against 24 us through the diagram) and the Jacobian
basis onto its five-point central differences (in a third of the AutoDiffXd basis' time), once the
compiled chain model is checked against the model diagram there (f, h at CHAIN_VERIFY_STATES
random states, the basis at one; a NaN fails; it is left out with a warning if it differs). This
holds also with sensors at lower rates, where the update itself stays in numpy. The estimated
trajectories stay those of the diagram path to about 1e-14 rad (tests/test_chain_model.py). At the
chain's singular configuration (q2 = ±pi/2) the chain model's f is NaN where the diagram's was a
huge finite number; either way the filter fails there, now with its "non-finite" error.

The output `state` is x̂_{k|k}, computed from the state and the inputs at t_k, so the
controller acts on the reading of the same instant; the discrete update stores it.

State, one discrete group per part (private: use `get_estimate`, `get_covariance`,
`get_sample_index`, `get_skipped_samples`, `set_estimate`, `set_sample_index`):
x̂, P, the Jacobian basis, the sample index k and the count of skipped channel
samples. The sample's computation is one cache entry (`eval_step`: an `EkfStep`,
shared by the `state` output and the update, which copies x̂ and P, and the basis only
when it was refreshed). The logged outputs `estimate`, `covariance` and
`skipped_samples` hold the last sample's stored values: at t_k, before the update,
those of sample k-1.
"""

import dataclasses
import math
import typing
import warnings

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.common.value import AbstractValue
from pydrake.math import inv
from pydrake.systems.framework import DiagramBuilder, LeafSystem, ValueProducer

from drake_pfl.checks import Checker
from drake_pfl.systems import compiled
from drake_pfl.systems.chain_model import ChainModel
from drake_pfl.systems.sensors import SensorsConfig, add_imus, measurement_channels


@dataclasses.dataclass(kw_only=True)
class EstimatorConfig:
    # The initial estimate; unset: the true initial state (scenario.initial_state).
    initial_q: list[float] | None = None  # [rad]
    initial_v: list[float] | None = None  # [rad/s]
    # Initial covariance: a full 2n x 2n matrix, or unset for diag(initial_std_q^2 ...,
    # initial_std_v^2 ...).
    initial_covariance: list[list[float]] | None = None
    initial_std_q: float = 0.1  # [rad]
    initial_std_v: float = 0.1  # [rad/s]
    # Process noise per sample: a full matrix, or unset for the diagonal from these
    # standard deviations (model and discretization error over one sample).
    process_covariance: list[list[float]] | None = None
    process_std_q: float = 3e-6  # [rad] (set so that the filter is consistent: NEES ~ 10)
    process_std_v: float = 1e-3  # [rad/s]
    # Measurement noise: a full matrix over the measurement vector, or unset for the
    # sensors' own white-noise variances.
    measurement_covariance: list[list[float]] | None = None
    # Samples between AutoDiffXd refreshes of the Jacobians A and H (a refresh costs
    # about 8 plain steps). The NEES test (tests/test_sensing.py, 36 samples, 99 %
    # interval 8.18..12.03 around 10) gives a mean of 10.22 at 20, 11.01 at 50 and 12.17
    # at 100 (inconsistent): 50 keeps the filter consistent.
    jacobian_period: int = 50

    def check(self, c: Checker, *, num_joints: int, num_measurements: int):
        """`num_measurements`: the size of the measurement vector (3 per channel)."""
        n = num_joints
        c.vector("initial_q", self.initial_q, n, what=f"the {n}-joint model")
        c.vector("initial_v", self.initial_v, n, what=f"the {n}-joint model")
        for name in ("initial_std_q", "initial_std_v", "process_std_q", "process_std_v"):
            c.positive(name, getattr(self, name))
        c.integer("jacobian_period", self.jacobian_period)
        c.require("jacobian_period", self.jacobian_period >= 1, f"must be at least 1, got {self.jacobian_period}")
        c.covariance("initial_covariance", self.initial_covariance, 2 * n)
        c.covariance("process_covariance", self.process_covariance, 2 * n)
        c.covariance("measurement_covariance", self.measurement_covariance, num_measurements)


def build_model(plant_builder, sensors: SensorsConfig):
    """The estimator's model: `plant_builder(builder) -> (plant, actuation)` plus the
    noise-free sensors; input port `wrench`, output port `measurement`."""
    builder = DiagramBuilder()
    plant, actuation = plant_builder(builder)
    builder.ExportInput(actuation.GetInputPort("wrench"), "wrench")
    measurement, _ = add_imus(builder, plant, sensors, with_noise=False)
    builder.ExportOutput(measurement, "measurement")
    diagram = builder.Build()
    diagram.set_name("estimator_model")
    return diagram


class EkfStep(typing.NamedTuple):
    """One sample of the filter at t_k, from the stored state and the inputs at t_k:
    what the discrete update at t_k stores."""

    x_hat: np.ndarray  # x̂_{k|k} (2n)
    P: np.ndarray  # P_{k|k} (2n x 2n)
    sample_index: int  # k + 1, the index of the next sample
    skipped_samples: int  # channel samples skipped so far, this sample's included
    # The Jacobian basis refreshed at this sample (see `_jacobian_basis`), or None
    # when the stored one was reused.
    jacobian_basis: np.ndarray | None = None


class StateEstimator(LeafSystem):
    """Input ports `measurement` (the IMU vector) and `wrench` (u held over the last
    sample). Output ports: `state` (x̂_{k|k}, 2n, computed from the inputs at t_k: what
    the controller acts on), and the stored values of the last sample, for logging:
    `estimate` (x̂), `covariance` (P, row-major, (2n)^2) and `skipped_samples` (1).

    Its state is private; read and set it with the methods below."""

    # Random states and wrenches at which a chain model is checked against the model diagram when
    # it is taken up, and the largest difference allowed, relative to 1 + |the diagram's value|.
    CHAIN_VERIFY_STATES = 5
    CHAIN_VERIFY_TOLERANCE = 1e-9

    def __init__(
        self,
        model,
        sensors: SensorsConfig,
        config: EstimatorConfig,
        *,
        period: float,
        x0: np.ndarray,
        chain_model: ChainModel | None = None,
    ):
        """`chain_model`: the same model as one compiled function (drake_pfl/systems/chain_model.py),
        for f, h and the Jacobians on the float path once the compiled kernels are taken up; it is
        checked against `model` then and left out (with a warning) if they differ."""
        super().__init__()
        self._model = model
        self._model_context = model.CreateDefaultContext()
        self._model_ad = model.ToAutoDiffXd()
        self._model_ad_context = self._model_ad.CreateDefaultContext()
        nx = self._model_context.num_continuous_states()
        nu = model.GetInputPort("wrench").size()
        channels = measurement_channels(sensors)
        ny = 3 * len(channels)
        self._nx, self._ny, self._nu, self._T = nx, ny, nu, period
        # (FixedInputPortValue.GetMutableData() marks the value changed: call it per change.)
        self._wrench_fixed = model.GetInputPort("wrench").FixValue(self._model_context, np.zeros(nu))
        self._wrench_fixed_ad = self._model_ad.GetInputPort("wrench").FixValue(
            self._model_ad_context, np.zeros(nu) * AutoDiffXd(0.0)
        )
        self._measurement_port = model.GetOutputPort("measurement")
        self._measurement_port_ad = self._model_ad.GetOutputPort("measurement")
        # Channel c is due every `ratio_c` samples.
        self._channel_ratios = np.array([int(round(1.0 / (period * ch.rate_hz))) for ch in channels])
        self._every_channel_every_sample = bool((self._channel_ratios == 1).all())
        self._I = np.eye(nx)
        self._Q = _covariance(
            config.process_covariance, [config.process_std_q] * (nx // 2) + [config.process_std_v] * (nx // 2)
        )
        stds = np.repeat([max(ch.noise.white_std, 1e-6) for ch in channels], 3)
        self._R = _covariance(config.measurement_covariance, stds)
        P0 = _covariance(
            config.initial_covariance, [config.initial_std_q] * (nx // 2) + [config.initial_std_v] * (nx // 2)
        )
        self._jacobian_period = config.jacobian_period
        # The compiled update (numba, `_ekf_kernel`) and the chain model's compiled f and h,
        # taken up after COMPILE_AFTER_SAMPLES samples or by `use_compiled_kernel`; until then
        # (and without them) the numpy path and the model diagram.
        self._kernel = None
        self._kernel_countdown = compiled.Countdown(COMPILE_AFTER_SAMPLES)
        self._chain = chain_model  # checked against the model diagram when taken up
        self._chain_in_use = False
        # The unit wrenches of the Jacobian refresh: u = 0, then each e_i.
        self._basis_wrenches = [u * AutoDiffXd(1.0) for u in np.vstack((np.zeros(nu), np.eye(nu)))]
        self._wrench_coefficients = np.ones(1 + nu)  # w = [1, u]: [F | H](x, u) = w @ basis
        # Discrete state, one group per part: x̂, P (row-major), the Jacobian basis (of
        # F = I + T A and H, see `_jacobian_basis`), the sample index k and the count
        # of skipped channel samples.
        self._x_index = self.DeclareDiscreteState(np.asarray(x0, float))
        self._P_index = self.DeclareDiscreteState(P0.ravel())
        self._basis_index = self.DeclareDiscreteState((1 + nu) * (nx + ny) * nx)
        self._k_index = self.DeclareDiscreteState(1)
        self._skipped_index = self.DeclareDiscreteState(1)
        self._measurement_in = self.DeclareVectorInputPort("measurement", ny)
        self._wrench_in = self.DeclareVectorInputPort("wrench", nu)
        step_prerequisites = {self.all_input_ports_ticket(), self.all_state_ticket()}
        self._step_cache = self.DeclareCacheEntry(
            "ekf_step",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._CalcStep),
            prerequisites_of_calc=step_prerequisites,
        )
        # x̂_{k|k} from the reading at t_k, for the controller.
        self._state_out = self.DeclareVectorOutputPort(
            "state",
            nx,
            lambda c, o: o.SetFromVector(self.eval_step(c).x_hat),
            prerequisites_of_calc=step_prerequisites,
        )

        # The stored estimate, covariance and count of skipped samples, as of the last
        # sample (for logging: at t_k these still hold sample k-1's values): state output
        # ports, which Drake evaluates without a Python callback.
        self._estimate_out = self.DeclareStateOutputPort("estimate", self._x_index)
        self._covariance_out = self.DeclareStateOutputPort("covariance", self._P_index)
        self._skipped_out = self.DeclareStateOutputPort("skipped_samples", self._skipped_index)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._Update)

    def get_measurement_input_port(self):
        return self._measurement_in

    def get_wrench_input_port(self):
        return self._wrench_in

    def get_state_output_port(self):
        return self._state_out

    def get_estimate_output_port(self):
        return self._estimate_out

    def get_covariance_output_port(self):
        return self._covariance_out

    def get_skipped_samples_output_port(self):
        return self._skipped_out

    # The stored state (as of the last sample) in `context` (this system's context).
    def get_estimate(self, context) -> np.ndarray:
        """The stored x̂ (a copy)."""
        return context.get_discrete_state(self._x_index).value().copy()

    def get_covariance(self, context) -> np.ndarray:
        """The stored P, nx x nx (a copy)."""
        return context.get_discrete_state(self._P_index).value().reshape(self._nx, self._nx).copy()

    def get_sample_index(self, context) -> int:
        """k: the index of the next sample (0 before the first; a multiple of
        jacobian_period refreshes the Jacobians)."""
        return int(context.get_discrete_state(self._k_index).value()[0])

    def get_skipped_samples(self, context) -> int:
        return int(context.get_discrete_state(self._skipped_index).value()[0])

    def set_estimate(self, context, x_hat, P=None):
        """Sets the stored x̂ and, if given, P (nx x nx)."""
        context.SetDiscreteState(self._x_index, np.asarray(x_hat, float))
        if P is not None:
            context.SetDiscreteState(self._P_index, np.asarray(P, float).reshape(-1))

    def set_sample_index(self, context, k: int):
        context.SetDiscreteState(self._k_index, [float(k)])

    def use_compiled_kernel(self) -> bool:
        """Takes up the compiled update now (numba: compiled, or loaded from its cache) for
        the common case (every channel sampled at every step), and the chain model's compiled
        f and h if there is one; True if the update is in use."""
        self._kernel_countdown = None
        if self._kernel is None and self._every_channel_every_sample:
            self._kernel = compiled_ekf_kernel()
        if self._chain is not None and not self._chain_in_use:
            if self._chain.use_compiled_kernel() and self._chain_agrees(self._chain):
                self._chain_in_use = True
            else:
                self._chain = None
        return self._kernel is not None

    def kernel_countdown(self):
        """The countdown to this estimator's take-up of its compiled update and chain model
        (`compiled.Countdown`: its samples left), or None if it has taken them up."""
        return self._kernel_countdown

    def evaluates_compiled(self) -> bool:
        """True if the update's covariance and gain arithmetic runs compiled (numba)."""
        return self._kernel is not None

    def model_evaluates_compiled(self) -> bool:
        """True if f and h run on the compiled chain model instead of the model diagram."""
        return self._chain_in_use

    def _chain_agrees(self, chain: ChainModel) -> bool:
        """The chain model's (compiled) f and h equal the model diagram's at CHAIN_VERIFY_STATES
        random states and wrenches (seeded), and its Jacobian basis the AutoDiffXd one at the
        first, to CHAIN_VERIFY_TOLERANCE; a warning names the worst difference if not (a NaN
        counts as infinitely far)."""
        rng = np.random.default_rng(0)
        worst = 0.0

        def farther(ours, theirs):
            if ours.shape != theirs.shape:
                return math.inf
            far = float(np.max(np.abs(ours - theirs) / (1.0 + np.abs(theirs)), initial=0.0))
            return far if far <= math.inf else math.inf  # NaN -> inf

        for i in range(self.CHAIN_VERIFY_STATES):
            x, u = rng.uniform(-1.0, 1.0, self._nx), rng.uniform(-100.0, 100.0, self._nu)
            self._wrench_fixed.GetMutableData().get_mutable_value().SetFromVector(u)
            worst = max(worst, farther(chain.f(x, u), self._f(x)), farther(chain.h(x, u), self._h(x)))
            if i == 0:
                # The basis, each block relative to 1 + its largest entry over the rows (a row's
                # block may be zero: the torque's part of an IMU reading on the yaw axis).
                ours, theirs = chain.jacobian_basis(x, self._nu, self._T), self._jacobian_basis(x)
                if ours.shape != theirs.shape:
                    worst = math.inf
                else:
                    m = self._nx * self._nx
                    for block in (slice(0, m), slice(m, None)):
                        scale = 1.0 + np.abs(theirs[:, block]).max()
                        far = float(np.abs(ours[:, block] - theirs[:, block]).max()) / scale
                        worst = max(worst, far if far <= math.inf else math.inf)
        if worst <= self.CHAIN_VERIFY_TOLERANCE:
            return True
        warnings.warn(
            f"StateEstimator: the chain model differs from the model diagram by {worst:.3g} (relative, "
            f"more than {self.CHAIN_VERIFY_TOLERANCE:g}); f, h and the Jacobians stay on the diagram",
            stacklevel=3,
        )
        return False

    def eval_step(self, context) -> EkfStep:
        """The filter's sample at the context's time: x̂_{k|k}, P_{k|k}, ... from the
        stored state and the inputs (cached; what the next discrete update stores)."""
        return self._step_cache.Eval(context)

    # The model: xdot = f(x, u) and y = h(x, u).
    def _f(self, x):
        self._model_context.SetContinuousState(x)
        return self._model.EvalTimeDerivatives(self._model_context).CopyToVector()

    def _h(self, x):
        self._model_context.SetContinuousState(x)
        return self._measurement_port.Eval(self._model_context)

    def _jacobian_basis(self, x):
        """The basis of F = I + T A and H at x, one row per wrench coefficient w =
        [1, u_1..u_nu]: row 0 [F_0 | H_0] = [I + T A_0 | H_0], row i [T A_i | H_i],
        each matrix flattened row-major, so that [F | H](x, u) = w @ basis."""
        nx, nu, T = self._nx, self._nu, self._T
        self._model_ad_context.SetContinuousState(InitializeAutoDiff(x).ravel())
        basis = np.empty((1 + nu, nx * nx + self._ny * nx))
        for i, u in enumerate(self._basis_wrenches):
            self._wrench_fixed_ad.GetMutableData().get_mutable_value().SetFromVector(u)
            basis[i, : nx * nx] = ExtractGradient(
                self._model_ad.EvalTimeDerivatives(self._model_ad_context).CopyToVector()
            ).ravel()
            basis[i, nx * nx :] = ExtractGradient(self._measurement_port_ad.Eval(self._model_ad_context)).ravel()
        basis[1:] -= basis[0]  # the unit wrenches' parts: A_i = A(x, e_i) - A(x, 0), likewise H_i
        basis[:, : nx * nx] *= T
        basis[0, : nx * nx] += self._I.ravel()
        return basis

    def _CalcStep(self, context, value):
        T, nx, ny = self._T, self._nx, self._ny
        state = context.get_discrete_state()
        # Copies: the context's arrays are read-only views, which numba would compile a second
        # signature of each kernel for.
        x = state.value(self._x_index).copy()
        P = state.value(self._P_index).reshape(nx, nx).copy()
        k = int(state.value(self._k_index)[0])
        skipped = int(state.value(self._skipped_index)[0])
        u = self._wrench_in.Eval(context)
        y = self._measurement_in.Eval(context)
        countdown = self._kernel_countdown
        if countdown is not None and countdown.due():
            # First: its check of the chain model moves the model diagram's state and wrench.
            self.use_compiled_kernel()
        if self._chain_in_use:  # the prediction and its reading in one compiled call
            x, h_x = self._chain.predict(x, u, T, k > 0)
        else:
            self._wrench_fixed.GetMutableData().get_mutable_value().SetFromVector(u)
            if k > 0:  # predict over [t_{k-1}, t_k) under u_{k-1}
                k1 = self._f(x)
                x = x + (0.5 * T) * (k1 + self._f(x + T * k1))
            h_x = self._h(x)

        refreshed = k % self._jacobian_period == 0
        if refreshed:
            basis = self._chain.jacobian_basis(x, self._nu, T) if self._chain_in_use else self._jacobian_basis(x)
        else:
            basis = state.value(self._basis_index).reshape(1 + self._nu, -1).copy()
        if self._kernel is not None and self._every_channel_every_sample and math.isfinite(sum(y.tolist())):
            # The common case compiled: every channel due and finite.
            x_new, P_new, ok = self._kernel(x, P, basis, u, self._Q, self._R, y, h_x, k > 0)
            if ok:
                value.set_value(EkfStep(x_new, P_new, k + 1, skipped, basis if refreshed else None))
                return
            # not finite: the numpy path below decides (and raises)
        w = self._wrench_coefficients
        w[1:] = u
        FH = w @ basis  # [F | H](x̄, u), F = I + T A
        if k > 0:
            F = FH[: nx * nx].reshape(nx, nx)
            P = F @ P @ F.T + self._Q
        # Channels due at this sample, and those of them with a finite reading (a
        # finite sum: every entry is finite).
        if self._every_channel_every_sample and np.isfinite(y.sum()):
            fine = None
        else:
            due = (k % self._channel_ratios) == 0
            fine = np.isfinite(y).reshape(-1, 3).all(axis=1) & due
            skipped += int(np.count_nonzero(due & ~fine))
            if fine.all():
                fine = None
        if fine is None or fine.any():
            H = FH[nx * nx :].reshape(ny, nx)
            if fine is None:
                R, innovation = self._R, y - h_x
            else:
                rows = np.repeat(fine, 3)
                H, R = H[rows], self._R[np.ix_(rows, rows)]
                innovation = y[rows] - h_x[rows]
            HP = H @ P
            K = (inv(HP @ H.T + R) @ HP).T  # P H^T S^-1 (P and S symmetric; Eigen's inverse)
            x = x + K @ innovation
            I_KH = self._I - K @ H
            P = I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form
        if not np.isfinite(x.sum() + P.sum()) and not (np.isfinite(x).all() and np.isfinite(P).all()):
            raise RuntimeError(f"StateEstimator: the estimate became non-finite at sample {k}")
        value.set_value(EkfStep(x, P, k + 1, skipped, basis if refreshed else None))

    def _Update(self, context, discrete_state):
        # discrete_state holds the current values on entry: the basis stays unless
        # refreshed.
        step = self.eval_step(context)
        discrete_state.set_value(self._x_index, step.x_hat)
        discrete_state.set_value(self._P_index, step.P.reshape(-1))
        discrete_state.set_value(self._k_index, [float(step.sample_index)])
        if step.skipped_samples != discrete_state.value(self._skipped_index)[0]:
            discrete_state.set_value(self._skipped_index, [float(step.skipped_samples)])
        if step.jacobian_basis is not None:
            discrete_state.set_value(self._basis_index, step.jacobian_basis.reshape(-1))


def _covariance(matrix, stds):
    if matrix is not None:
        return np.asarray(matrix, dtype=float)
    return np.diag(np.square(np.asarray(stds, dtype=float)))


# The update's arithmetic compiled (numba, when installed), for the common case of every
# channel due and finite: the same formulas as `_CalcStep`'s numpy path, [F | H] = w @ basis,
# P̄ = F P F^T + Q (when `predict`), S = H P̄ H^T + R, K = P̄ H^T S^-1 (S^-1 by Gaussian
# elimination with partial pivoting on S K^T = H P̄, instead of Eigen's inverse), x̂ = x̄ + K (y -
# h), the Joseph form, in explicit loops: equal to the numpy path to rounding (tested), not to
# the bit. `ok` is False when the result is not finite (then the numpy path decides).
def _ekf_kernel(x_bar, P, basis, u, Q, R, y, h, predict):  # pragma: no cover (compiled)
    # The loops run along rows (independent lanes, so they vectorize without reordering sums).
    nx = x_bar.shape[0]
    ny = y.shape[0]
    nu = u.shape[0]
    m = nx * nx
    FH = basis[0].copy()
    for j in range(nu):
        uj = u[j]
        row = basis[1 + j]
        for c in range(FH.shape[0]):
            FH[c] += uj * row[c]
    P1 = np.empty((nx, nx))
    if predict:
        FP = np.zeros((nx, nx))  # F P
        FT = np.empty((nx, nx))  # F^T
        for i in range(nx):
            for k in range(nx):
                f = FH[i * nx + k]
                FT[k, i] = f
                for j in range(nx):
                    FP[i, j] += f * P[k, j]
        for i in range(nx):
            for j in range(nx):
                P1[i, j] = Q[i, j]
            for k in range(nx):
                f = FP[i, k]
                for j in range(nx):
                    P1[i, j] += f * FT[k, j]
    else:
        for i in range(nx):
            for j in range(nx):
                P1[i, j] = P[i, j]
    H = np.empty((ny, nx))
    HT = np.empty((nx, ny))
    for r in range(ny):
        for j in range(nx):
            H[r, j] = FH[m + r * nx + j]
            HT[j, r] = H[r, j]
    HP = np.zeros((ny, nx))  # H P̄
    for r in range(ny):
        for k in range(nx):
            hk = H[r, k]
            for j in range(nx):
                HP[r, j] += hk * P1[k, j]
    S = R.copy()  # H P̄ H^T + R
    for r in range(ny):
        for k in range(nx):
            a = HP[r, k]
            for c in range(ny):
                S[r, c] += a * HT[k, c]
    # S Z = H P̄ solved for Z = K^T (S symmetric), by elimination with partial pivoting.
    Z = HP.copy()
    for col in range(ny):
        piv = col
        best = abs(S[col, col])
        for r in range(col + 1, ny):
            if abs(S[r, col]) > best:
                best = abs(S[r, col])
                piv = r
        if piv != col:
            for c in range(ny):
                S[col, c], S[piv, c] = S[piv, c], S[col, c]
            for c in range(nx):
                Z[col, c], Z[piv, c] = Z[piv, c], Z[col, c]
        d = S[col, col]
        for r in range(col + 1, ny):
            factor = S[r, col] / d
            if factor != 0.0:
                for c in range(col + 1, ny):
                    S[r, c] -= factor * S[col, c]
                for c in range(nx):
                    Z[r, c] -= factor * Z[col, c]
    for col in range(ny - 1, -1, -1):
        for k in range(col + 1, ny):
            s = S[col, k]
            for c in range(nx):
                Z[col, c] -= s * Z[k, c]
        d = S[col, col]
        for c in range(nx):
            Z[col, c] /= d
    x_new = x_bar.copy()
    for r in range(ny):
        e = y[r] - h[r]
        for i in range(nx):
            x_new[i] += Z[r, i] * e
    IKHT = np.zeros((nx, nx))  # (I - K H)^T = I - H^T Z
    for i in range(nx):
        IKHT[i, i] = 1.0
    for r in range(ny):
        for i in range(nx):
            a = H[r, i]
            for j in range(nx):
                IKHT[i, j] -= a * Z[r, j]
    A = np.zeros((nx, nx))  # (I - K H) P̄
    for i in range(nx):
        for k in range(nx):
            a = IKHT[k, i]
            for j in range(nx):
                A[i, j] += a * P1[k, j]
    KR = np.zeros((nx, ny))  # K R
    for r in range(ny):
        for i in range(nx):
            z = Z[r, i]
            for c in range(ny):
                KR[i, c] += z * R[r, c]
    P_new = np.zeros((nx, nx))  # A (I - K H)^T + K R K^T
    for i in range(nx):
        for k in range(nx):
            a = A[i, k]
            for j in range(nx):
                P_new[i, j] += a * IKHT[k, j]
        for c in range(ny):
            a = KR[i, c]
            for j in range(nx):
                P_new[i, j] += a * Z[c, j]
    total = 0.0
    for i in range(nx):
        total += x_new[i]
        for j in range(nx):
            total += P_new[i, j]
    return x_new, P_new, math.isfinite(total)


_COMPILED = {}  # "ekf": the compiled _ekf_kernel, or None without numba
# Samples on the numpy path before a filter takes up the compiled update
# (drake_pfl/systems/compiled.py).
COMPILE_AFTER_SAMPLES = compiled.COMPILE_AFTER_CALLS


def _warm_up_ekf():
    nx, ny, nu = 2, 1, 1
    x, P, basis = np.zeros(nx), np.eye(nx), np.zeros((1 + nu, nx * nx + ny * nx))
    return x, P, basis, np.zeros(nu), np.eye(nx), np.eye(ny), np.zeros(ny), np.zeros(ny), True


def compiled_ekf_kernel():
    """`_ekf_kernel` compiled by numba (cached on disk), or None when numba is not installed or
    DRAKE_PFL_NO_NUMBA is set (then the update stays in numpy)."""
    return compiled.compiled(
        _COMPILED,
        "ekf",
        _ekf_kernel,
        _warm_up_ekf,
        what="StateEstimator: the compiled update",
        fallback="numpy",
        nogil=True,
        error_model="numpy",
    )
