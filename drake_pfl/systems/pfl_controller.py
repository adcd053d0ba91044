"""The paper's partial feedback linearization laws as a Drake LeafSystem.

Symbols and equations follow Das and Ott, arXiv 2510.14072 (equation labels of its
LaTeX source); the wrench u = [Fx, Fy, tau_z] is expressed in the yaw-free cable frame C
(docs/conventions.md).

    Lambda_y = (B^T M^-1 J_u^T)^-1                                   eq:dyn_y_pd+_var
    mu_y     = Lambda_y B^T M^-1 C qdot,   rho_y = Lambda_y B^T M^-1 g
    lambda_c = A M^-1 J_u^T,  mu_c = A M^-1 C qdot,  rho_c = A M^-1 g eq:extract
    G = Lambda_y [I 0]^T,     R = mu_y + rho_y - K_dy ydot~ - K_py y~ eq:u_2
    v_a  = (lambda_c G)^-1 (mu_c + rho_c - lambda_c R - K_dc qdot_c~ - K_pc q_c~)   eq:qa_ref
    v̄_a  = v_a + (lambda_c G)^-1 lambda_c (-K_dy ydot~ - K_py y~)                  eq:qa_ref_bar
    u    = G v_a (standard PFL, "pfl_s")  or  G v̄_a (PFL with coupling, "pfl_c")  + R
                                                                     u:proposed

M, C qdot, g and J_u come from the controller's own MultibodyPlant of the nominal
parameters, never from the simulated plant.

Two evaluations of the same law (tests/test_controller.py holds them equal):

- The expression path, for AutoDiffXd (what `Linearize` differentiates): the equations
  above as written, with M^-1 by `pydrake.math.inv`.
- The lean path, for float (what a simulation calls at every sample): the wrench acts on
  the platform only, above the passive joints in the chain, so J_u = [J_y 0] (checked at
  construction). With M = [[M_yy, M_yc], [M_cy, M_cc]], P = M_cc^-1 M_cy and the Schur
  complement S = M_yy - M_yc P, block elimination of M^-1 gives
      Lambda_y^-1 = S^-1 J_y^T,   Lambda_y = J_y^-T S,   lambda_c = -P Lambda_y^-1,
      lambda_c G  = -P [I 0]^T,
  and substituting these and M^-1 h (h = C qdot + g) into eq:qa_ref, eq:qa_ref_bar and
  u:proposed (see `_lean_3_2`) leaves only 2 x 2 and 3 x 3 inverses (closed form) and
  products, in plain Python floats, after one CalcMassMatrix and one inverse-dynamics pass
  for h; J_y comes from a closed form in one joint angle fitted and verified against the
  plant at construction (`_fit_output_jacobian`; the plant's Jacobian when none fits).
  Block sizes other than (n_y, n_c) = (3, 2) and (1, 1), or a J_u acting on passive
  joints, take the expression path. The two condition numbers are the same 1-norm ones,
  ||A||_1 ||A^-1||_1, of the same matrices (that of Lambda_y^-1 first bounded, and computed
  exactly only when the bound does not clear the threshold: the same decisions).
- The compiled kernel (numba, `_kernel_3_2`): the lean path's arithmetic for (3, 2), the
  same operations in the same order, taken up after COMPILE_AFTER_CALLS calls; whenever
  it cannot vouch for its wrench (a refusal, a non-finite value) the Python lean path
  decides. Tests hold all three paths equal; docs/performance.md has the timings.
- The sample kernel (numba, `_sample_kernel`): the periodic update's common case in one
  compiled call, the chain model's M and h, `_kernel_3_2` and, with four thrusters, the
  allocation's closed form, taken up with the compiled kernel once it equals those parts called
  one by one, to the bit (a refusal or a state that is not finite leaves the steps above to decide).

With `period`, the controller holds its wrench: u is its discrete state, updated every
`period` seconds (offset 0, initially zero) from the inputs at that instant, and the
`wrench` output reports the held value (no direct feedthrough), exactly like a
`ZeroOrderHold(period)` after the unheld controller, without that system's extra event.

With `period` and `thrusters` (a `ThrustersConfig`), the update also runs the flight
controller's mixer: the thrusters' allocation of that sample's u at that sample's state
(`thrusters.ThrustAllocation.CalcThrustCommand`, the actuator's code), held as a second discrete
state and reported by the `thrust_command` output. That is what `thrusters.MakeThrusters(...,
period=)` computes with its own allocation system and ZeroOrderHold, in one Python update per
sample instead of two Python callbacks (tests/test_thrusters.py holds the two loops equal).
"""

import copy
import dataclasses
import math
import warnings

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractValue
from pydrake.math import inv as drake_inv
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces
from pydrake.systems.framework import EventStatus, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_pfl.checks import Checker, divergence_reason
from drake_pfl.model import PLATFORM_BODY, WRENCH_FRAME, WrenchJacobian, get_mechanism, make_plant
from drake_pfl.systems import compiled
from drake_pfl.systems.chain_model import ChainModel, compiled_mass_bias_kernel, mass_bias_kernel, warm_up_mass_bias
from drake_pfl.systems.crane import base_acceleration_generalized_forces
from drake_pfl.systems.thrusters import (
    ThrustAllocation_,
    closed_form_kernel,
    compiled_closed_form,
)

CONTROLLER_MODES = ("pfl_s", "pfl_c")
# Bounds on what no physical run needs (one line at load time instead of a crawling integrator).
MAX_RATE_HZ = 1e5
MAX_GAIN = 1e7
_TWO_PI = 2 * np.pi

# docs/conventions.md section 3, "simulation" gains of the full model; a mechanism picks
# the entries of its joints through Mechanism.gain_index_y / gain_index_c.
PAPER_SIMULATION_GAINS = {
    "Kpy": (4230.0, 4230.0, 30.0),
    "Kdy": (3950.0, 3950.0, 10.0),
    "Kpc": (2200.0, 2200.0),
    "Kdc": (50.0, 50.0),
}
_GAIN_GROUP = {"Kpy": "y", "Kdy": "y", "Kpc": "c", "Kdc": "c"}

_LAMBDA_Y_NAME = "Lambda_y^-1 = B^T M^-1 J_u^T"
_LAMBDA_Y_HINT = "the wrench loses authority over the outputs (the joint chain is singular at q2 = +-pi/2)"
_LAMBDA_C_G_NAME = "lambda_c G"
_LAMBDA_C_G_HINT = "q_a loses authority over the load's swing (e.g. at q5 = +-pi/2)"


@dataclasses.dataclass(kw_only=True)
class PflControllerParams:
    """Options of `PflController`. Gains are the diagonals of K_py, K_dy (over the
    outputs y) and K_pc, K_dc (over the passive joints q_c); unset gains take the paper's
    simulation gains of the corresponding joints."""

    mode: str = "pfl_c"  # pfl_s | pfl_c
    Kpy: list[float] | None = None
    Kdy: list[float] | None = None
    Kpc: list[float] | None = None
    Kdc: list[float] | None = None
    # Gravity and Coriolis compensation (the mu and rho terms); the paper's experiments
    # drop them.
    compensation: bool = True
    # Controller update rate [Hz] in simulation (a zero-order hold on the wrench).
    rate_hz: float = 1000.0
    # Largest 1-norm condition number of Lambda_y^-1 and lambda_c G accepted before the
    # controller refuses to act. Both are about 1e2 over the paper's workspace and grow as
    # 1/distance to a singular configuration (q2 = +-pi/2, q5 = +-pi/2): 1e4 stops the
    # controller within about 2e-4 rad of one.
    max_condition_number: float = 1e4

    def check(self, c: Checker, *, mechanism) -> None:
        """The rules of the controller's options for `mechanism`."""
        c.choice("mode", self.mode, CONTROLLER_MODES)
        ny, nc = mechanism.num_outputs, mechanism.num_passive
        for name, length in (("Kpy", ny), ("Kdy", ny), ("Kpc", nc), ("Kdc", nc)):
            c.vector(name, getattr(self, name), length, low=0.0, low_open=True, high=MAX_GAIN, what=mechanism.name)
        c.positive("rate_hz", self.rate_hz, high=MAX_RATE_HZ, unit=" Hz")
        c.number("max_condition_number", self.max_condition_number, low=1.0, high=1e12)


def resolve_gains(params: PflControllerParams, mechanism) -> dict[str, np.ndarray]:
    """The four gain diagonals for `mechanism`, from `params` or the paper's defaults."""
    gains = {}
    for name, group in _GAIN_GROUP.items():
        value = getattr(params, name)
        if value is None:
            index = mechanism.gain_index_y if group == "y" else mechanism.gain_index_c
            value = [PAPER_SIMULATION_GAINS[name][i] for i in index]
        gains[name] = np.asarray(value, dtype=float)
    return gains


class ControllerError(RuntimeError):
    """The PFL law cannot be evaluated at this input."""


class IllConditionedError(ControllerError):
    """A matrix the PFL law inverts is (nearly) singular."""


def _ill_conditioned(name, hint, cond, max_cond, q) -> IllConditionedError:
    return IllConditionedError(
        f"PflController: {name} is ill-conditioned (1-norm condition number "
        f"{cond:.3g} > controller.max_condition_number = {max_cond:.3g}) "
        f"at q = {np.array2string(np.asarray(q, dtype=float).ravel(), precision=4)} rad: "
        f"{hint}"
    )


# Small matrices of the lean path as flat row-major tuples of Python floats: for 2 x 2
# and 3 x 3 blocks, unrolled float arithmetic is several times cheaper than numpy calls.
def _mul3(A, B):
    """A B of two 3 x 3 matrices."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (
        a0 * b0 + a1 * b3 + a2 * b6,
        a0 * b1 + a1 * b4 + a2 * b7,
        a0 * b2 + a1 * b5 + a2 * b8,
        a3 * b0 + a4 * b3 + a5 * b6,
        a3 * b1 + a4 * b4 + a5 * b7,
        a3 * b2 + a4 * b5 + a5 * b8,
        a6 * b0 + a7 * b3 + a8 * b6,
        a6 * b1 + a7 * b4 + a8 * b7,
        a6 * b2 + a7 * b5 + a8 * b8,
    )


def _norm1_3(A):
    """||A||_1 = max_j sum_i |A_ij| of a 3 x 3 matrix."""
    a, b, c, d, e, f, g, h, i = A
    return max(abs(a) + abs(d) + abs(g), abs(b) + abs(e) + abs(h), abs(c) + abs(f) + abs(i))


# The lean kernel of n_y = 3, n_c = 2 compiled (numba, when installed): the arithmetic of
# `_lean_3_2` (same operations in the same order, so the same floats), J_y from the fitted closed
# form, the state error and the PD terms, for the common case only. It writes the wrench into u
# (3,) and returns True; it returns False (then the Python path decides, refuses or acts exactly
# as before, and u holds nothing to use) when an input or the wrench is not finite or either
# condition figure (the bound for Lambda_y^-1) is above the threshold. Writing into the caller's
# u, not returning a new array, spares numba's boxing of one (about 1 us a call).
# Compiled when first taken up and cached on disk (docs/performance.md: several seconds once,
# about 1 s per process from the cache with numba's import; 15 % of a 30 s case A run saved).
def _kernel_3_2(M, h, x, x_ref, q_j, jacobian, gains, wrap, coupling, max_cond, u):  # pragma: no cover (compiled)
    e0, e1, e2, e3, e4 = x[0] - x_ref[0], x[1] - x_ref[1], x[2] - x_ref[2], x[3] - x_ref[3], x[4] - x_ref[4]
    e5, e6, e7, e8, e9 = x[5] - x_ref[5], x[6] - x_ref[6], x[7] - x_ref[7], x[8] - x_ref[8], x[9] - x_ref[9]
    if not math.isfinite(e0 + e1 + e2 + e3 + e4 + e5 + e6 + e7 + e8 + e9):
        return False
    for i in wrap:  # the yaw errors into [-pi, pi] (q only: i < 5)
        if i == 0:
            e0 -= _TWO_PI * round(e0 / _TWO_PI)
        elif i == 1:
            e1 -= _TWO_PI * round(e1 / _TWO_PI)
        elif i == 2:
            e2 -= _TWO_PI * round(e2 / _TWO_PI)
        elif i == 3:
            e3 -= _TWO_PI * round(e3 / _TWO_PI)
        else:
            e4 -= _TWO_PI * round(e4 / _TWO_PI)
    kp0, kp1, kp2, kd0, kd1, kd2, kc0, kc1, kdc0, kdc1 = (
        gains[0],
        gains[1],
        gains[2],
        gains[3],
        gains[4],
        gains[5],
        gains[6],
        gains[7],
        gains[8],
        gains[9],
    )
    y0, y1, y2 = -(kp0 * e0 + kd0 * e5), -(kp1 * e1 + kd1 * e6), -(kp2 * e2 + kd2 * e7)
    pc0, pc1 = -(kc0 * e3 + kdc0 * e8), -(kc1 * e4 + kdc1 * e9)
    # J_y = A + B cos(q_j) + C sin(q_j) (rows of `jacobian`: A, B, C, row-major J_y)
    c, s = math.cos(q_j), math.sin(q_j)
    j0 = jacobian[0, 0] + (jacobian[1, 0] * c + jacobian[2, 0] * s)
    j1 = jacobian[0, 1] + (jacobian[1, 1] * c + jacobian[2, 1] * s)
    j2 = jacobian[0, 2] + (jacobian[1, 2] * c + jacobian[2, 2] * s)
    j3 = jacobian[0, 3] + (jacobian[1, 3] * c + jacobian[2, 3] * s)
    j4 = jacobian[0, 4] + (jacobian[1, 4] * c + jacobian[2, 4] * s)
    j5 = jacobian[0, 5] + (jacobian[1, 5] * c + jacobian[2, 5] * s)
    j6 = jacobian[0, 6] + (jacobian[1, 6] * c + jacobian[2, 6] * s)
    j7 = jacobian[0, 7] + (jacobian[1, 7] * c + jacobian[2, 7] * s)
    j8 = jacobian[0, 8] + (jacobian[1, 8] * c + jacobian[2, 8] * s)
    m00, m01, m02, m03, m04 = M[0, 0], M[0, 1], M[0, 2], M[0, 3], M[0, 4]
    m10, m11, m12, m13, m14 = M[1, 0], M[1, 1], M[1, 2], M[1, 3], M[1, 4]
    m20, m21, m22, m23, m24 = M[2, 0], M[2, 1], M[2, 2], M[2, 3], M[2, 4]
    m30, m31, m32, m33, m34 = M[3, 0], M[3, 1], M[3, 2], M[3, 3], M[3, 4]
    m40, m41, m42, m43, m44 = M[4, 0], M[4, 1], M[4, 2], M[4, 3], M[4, 4]
    det = m33 * m44 - m34 * m43
    if det == 0.0:
        return False
    r = 1.0 / det
    i00, i01, i10, i11 = m44 * r, -m34 * r, -m43 * r, m33 * r
    p00, p01, p02 = i00 * m30 + i01 * m40, i00 * m31 + i01 * m41, i00 * m32 + i01 * m42
    p10, p11, p12 = i10 * m30 + i11 * m40, i10 * m31 + i11 * m41, i10 * m32 + i11 * m42
    s0, s1, s2 = m00 - m03 * p00 - m04 * p10, m01 - m03 * p01 - m04 * p11, m02 - m03 * p02 - m04 * p12
    s3, s4, s5 = m10 - m13 * p00 - m14 * p10, m11 - m13 * p01 - m14 * p11, m12 - m13 * p02 - m14 * p12
    s6, s7, s8 = m20 - m23 * p00 - m24 * p10, m21 - m23 * p01 - m24 * p11, m22 - m23 * p02 - m24 * p12
    a0, a3, a6 = j4 * j8 - j5 * j7, j5 * j6 - j3 * j8, j3 * j7 - j4 * j6
    det_J = j0 * a0 + j1 * a3 + j2 * a6
    a0, a3, a6 = s4 * s8 - s5 * s7, s5 * s6 - s3 * s8, s3 * s7 - s4 * s6
    det_S = s0 * a0 + s1 * a3 + s2 * a6
    if det_J == 0.0 or det_S == 0.0:
        return False
    r = 1.0 / det_J
    k0, k1, k2 = (j4 * j8 - j5 * j7) * r, (j2 * j7 - j1 * j8) * r, (j1 * j5 - j2 * j4) * r
    k3, k4, k5 = (j5 * j6 - j3 * j8) * r, (j0 * j8 - j2 * j6) * r, (j2 * j3 - j0 * j5) * r
    k6, k7, k8 = (j3 * j7 - j4 * j6) * r, (j1 * j6 - j0 * j7) * r, (j0 * j4 - j1 * j3) * r
    r = 1.0 / det_S
    t0, t1, t2 = a0 * r, (s2 * s7 - s1 * s8) * r, (s1 * s5 - s2 * s4) * r
    t3, t4, t5 = a3 * r, (s0 * s8 - s2 * s6) * r, (s2 * s3 - s0 * s5) * r
    t6, t7, t8 = a6 * r, (s1 * s6 - s0 * s7) * r, (s0 * s4 - s1 * s3) * r
    cond = (
        max(abs(t0) + abs(t3) + abs(t6), abs(t1) + abs(t4) + abs(t7), abs(t2) + abs(t5) + abs(t8))
        * max(abs(j0) + abs(j1) + abs(j2), abs(j3) + abs(j4) + abs(j5), abs(j6) + abs(j7) + abs(j8))
        * max(abs(k0) + abs(k1) + abs(k2), abs(k3) + abs(k4) + abs(k5), abs(k6) + abs(k7) + abs(k8))
        * max(abs(s0) + abs(s3) + abs(s6), abs(s1) + abs(s4) + abs(s7), abs(s2) + abs(s5) + abs(s8))
    )
    if not cond <= max_cond:
        return False
    a, b, cc, d = -p00, -p01, -p10, -p11
    det = a * d - b * cc
    if det == 0.0:
        return False
    r = 1.0 / det
    g00, g01, g10, g11 = d * r, -b * r, -cc * r, a * r
    cond = max(abs(a) + abs(cc), abs(b) + abs(d)) * max(abs(g00) + abs(g10), abs(g01) + abs(g11))
    if not cond <= max_cond:
        return False
    h0, h1, h2, h3, h4 = h[0], h[1], h[2], h[3], h[4]
    c0, c1 = i00 * h3 + i01 * h4, i10 * h3 + i11 * h4
    w0, w1 = c0 + pc0, c1 + pc1
    if not coupling:  # + P Lambda_y^-1 pd_y, Lambda_y^-1 = S^-1 J_y^T (as _mul3)
        l0, l1, l2 = t0 * j0 + t1 * j1 + t2 * j2, t0 * j3 + t1 * j4 + t2 * j5, t0 * j6 + t1 * j7 + t2 * j8
        l3, l4, l5 = t3 * j0 + t4 * j1 + t5 * j2, t3 * j3 + t4 * j4 + t5 * j5, t3 * j6 + t4 * j7 + t5 * j8
        l6, l7, l8 = t6 * j0 + t7 * j1 + t8 * j2, t6 * j3 + t7 * j4 + t8 * j5, t6 * j6 + t7 * j7 + t8 * j8
        a0, a1, a2 = l0 * y0 + l1 * y1 + l2 * y2, l3 * y0 + l4 * y1 + l5 * y2, l6 * y0 + l7 * y1 + l8 * y2
        w0 += p00 * a0 + p01 * a1 + p02 * a2
        w1 += p10 * a0 + p11 * a1 + p12 * a2
    v0, v1 = g00 * w0 + g01 * w1, g10 * w0 + g11 * w1
    b0 = s0 * v0 + s1 * v1 + h0 - m03 * c0 - m04 * c1
    b1 = s3 * v0 + s4 * v1 + h1 - m13 * c0 - m14 * c1
    b2 = s6 * v0 + s7 * v1 + h2 - m23 * c0 - m24 * c1
    u[0] = k0 * b0 + k3 * b1 + k6 * b2 + y0
    u[1] = k1 * b0 + k4 * b1 + k7 * b2 + y1
    u[2] = k2 * b0 + k5 * b1 + k8 * b2 + y2
    return math.isfinite(u[0]) and math.isfinite(u[1]) and math.isfinite(u[2])


_COMPILED = {}  # "3_2": the compiled _kernel_3_2, or None without numba
# Calls of the Python lean path before a controller takes up the compiled kernel
# (drake_pfl/systems/compiled.py).
COMPILE_AFTER_CALLS = compiled.COMPILE_AFTER_CALLS


def _warm_up_3_2():
    M = np.asfortranarray(np.eye(5))  # CalcMassMatrix's layout
    x, gains, wrap = np.zeros(10), np.ones(10), np.zeros(1, dtype=np.int64)
    return M, np.zeros(5), x, x, 0.0, np.zeros((3, 9)), gains, wrap, True, 1.0, np.empty(3)


def compiled_kernel_3_2():
    """`_kernel_3_2` compiled by numba (cached on disk), or None when numba is not installed or
    DRAKE_PFL_NO_NUMBA is set (then the lean path stays in Python)."""
    return compiled.compiled(
        _COMPILED,
        "3_2",
        _kernel_3_2,
        _warm_up_3_2,
        what="PflController: the compiled kernel",
        fallback="Python",
        nogil=True,
    )


# One controller sample on the compiled path in one call (the periodic update's common case):
# the chain model's M and h (chain_model.mass_bias_kernel, into M and h), the law
# (_kernel_3_2 on M's transpose, column-major like CalcMassMatrix, and h, or zeros without
# compensation) and, with the allocation's closed form, the thrusts (thrusters.closed_form_kernel
# at the yaw angle offset + sign * x[position]; position -1: the offset alone): the calls the
# update makes one by one, so the same floats (checked when taken up: `_take_up_sample_kernel`).
# Their constant arguments are packed into `floats` and `ints` (`_pack_sample_arguments`, the
# layout below), since numba's dispatch costs about 65 ns per array argument. True when the
# wrench u (and the thrusts f) are written; False, with nothing written to f, when the state is
# not finite (its sum, the update's own test), a joint speed is beyond +-v_max (the divergence
# test, `divergence_velocity`) or the law refuses: the update then decides on the Python path.
# One call in place of three spares their dispatch (docs/performance.md).
_SF_MAX_COND, _SF_TAU_LOW, _SF_TAU_HIGH, _SF_F_MIN, _SF_F_MAX, _SF_V_MAX = 0, 1, 2, 3, 4, 5
_SF_YAW, _SF_G, _SF_JACOBIAN, _SF_Q, _SF_LOW, _SF_HIGH, _SF_NVEC, _SF_GAINS = 6, 9, 12, 39, 51, 55, 59, 63
# floats: the scalars above (v_max: the divergence bound on the joint speeds the update tests, inf
# for none); yaw (position or -1, offset, sign); g_W (3); J_y's fit (3 x 9); Q (4 x 3), low, high,
# n (4 each); the gains (2 nv); then the chain table (links x columns, row-major).
_SI_POSITION, _SI_ALLOCATE, _SI_COMPENSATION, _SI_COUPLING, _SI_LINKS, _SI_COLUMNS, _SI_WRAPS = range(7)
# ints: q_j's position, allocate, compensation, coupling (0 or 1), the chain's links and columns,
# the number of yaw wraps, then the wraps.


def _sample_kernel(x, x_ref, floats, ints, M, h, u, f):  # pragma: no cover (compiled)
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i]
    if not math.isfinite(s):
        return False
    nx = x.shape[0]
    v_max = floats[_SF_V_MAX]
    for i in range(nx // 2, nx):
        if x[i] > v_max or x[i] < -v_max:
            return False
    links, columns = ints[_SI_LINKS], ints[_SI_COLUMNS]
    start = _SF_GAINS + nx
    chain = floats[start : start + links * columns].reshape((links, columns))
    mass_bias_kernel(x, chain, floats[_SF_G : _SF_G + 3], M, h)
    h_law = h if ints[_SI_COMPENSATION] != 0 else np.zeros(h.shape[0])
    jacobian = floats[_SF_JACOBIAN : _SF_JACOBIAN + 27].reshape((3, 9))
    gains = floats[_SF_GAINS : _SF_GAINS + nx]
    wrap = ints[_SI_WRAPS + 1 : _SI_WRAPS + 1 + ints[_SI_WRAPS]]
    coupling = ints[_SI_COUPLING] != 0
    q_j = x[ints[_SI_POSITION]]
    if not _kernel_3_2(M.T, h_law, x, x_ref, q_j, jacobian, gains, wrap, coupling, floats[_SF_MAX_COND], u):
        return False
    if ints[_SI_ALLOCATE] != 0:
        yaw = (
            floats[_SF_YAW + 1]
            if floats[_SF_YAW] < 0.0
            else floats[_SF_YAW + 1] + floats[_SF_YAW + 2] * x[int(floats[_SF_YAW])]
        )
        Q = floats[_SF_Q : _SF_Q + 12].reshape((4, 3))
        low, high, nvec = (
            floats[_SF_LOW : _SF_LOW + 4],
            floats[_SF_HIGH : _SF_HIGH + 4],
            floats[_SF_NVEC : _SF_NVEC + 4],
        )
        tau_low, tau_high = floats[_SF_TAU_LOW], floats[_SF_TAU_HIGH]
        closed_form_kernel(u, yaw, Q, low, high, nvec, tau_low, tau_high, floats[_SF_F_MIN], floats[_SF_F_MAX], f)
    return True


def _pack_sample_arguments(chain, g_W, compensation, law, allocation=None):
    """(floats, ints) of `_sample_kernel` for the chain table `chain`, the field g_W, the law's
    constant arguments `law` (q_j's position, the J_y fit (3 x 9), gains, wraps, coupling,
    max_cond: PflController's `_compiled_args`) and, for the thrusts, `allocation`: (the yaw map's
    position or None, offset, sign, and the closed form's Q, low, high, n, tau_low, tau_high,
    f_min, f_max: ThrustAllocation's `_compiled_args`); None: no thrusts. No divergence bound
    (inf: the controller writes its own into floats[_SF_V_MAX] once it has verified the kernel)."""
    position, jacobian, gains, wrap, coupling, max_cond = law
    yaw, Q, low, high, nvec, tau_low, tau_high, f_min, f_max = (
        ((-1.0, 0.0, 1.0), np.zeros((4, 3)), *[np.zeros(4)] * 3, 0.0, 0.0, 0.0, 0.0)
        if allocation is None
        else allocation
    )
    floats = np.concatenate(
        [
            [max_cond, tau_low, tau_high, f_min, f_max, math.inf],
            [-1.0 if yaw[0] is None else float(yaw[0]), yaw[1], yaw[2]],
            g_W, np.ravel(jacobian), np.ravel(Q), low, high, nvec, gains, np.ravel(chain),
        ]
    )  # fmt: skip
    ints = np.array(
        [position, allocation is not None, compensation, coupling, *chain.shape, len(wrap), *wrap], dtype=np.int64
    )
    assert floats.size == _SF_GAINS + len(gains) + chain.size and np.shape(jacobian) == (3, 9)
    return floats, ints


def _warm_up_sample():
    """Arguments of the sample kernel's types, at a state that is not finite (the call returns at
    once); the state read-only, as the update passes it (a view of its input's value)."""
    _, chain, g_W, _, _ = warm_up_mass_bias()
    _, _, _, _, _, jacobian, gains, wrap, _, _, u = _warm_up_3_2()
    floats, ints = _pack_sample_arguments(chain, g_W, True, (0, jacobian, gains, wrap, True, 1.0))
    x = np.full(10, math.nan)
    x.setflags(write=False)
    return x, np.zeros(10), floats, ints, np.zeros((5, 5)), np.zeros(5), u, np.empty(4)


def compiled_sample_kernel():
    """`_sample_kernel` compiled by numba (cached on disk) with the compiled law, chain model and
    allocation it calls, or None (then the update calls them one by one)."""
    parts = {
        "_kernel_3_2": compiled_kernel_3_2(),
        "mass_bias_kernel": compiled_mass_bias_kernel(),
        "closed_form_kernel": compiled_closed_form(),
    }
    if any(kernel is None for kernel in parts.values()):
        return None
    return compiled.compiled(
        _COMPILED,
        "sample",
        _sample_kernel,
        _warm_up_sample,
        what="PflController: the compiled sample kernel",
        fallback="its parts one by one",
        linked=parts,
        foreign_verified=True,
        nogil=True,
    )


def _fit_output_jacobian(plant, wrench_jacobian, mechanism, num_outputs, samples=8, tol=1e-12):
    """J_y(q) = A + B cos(q_j) + C sin(q_j) for one joint j of `mechanism` (by name), or a
    constant A, fitted at q_j = 0, +-pi/2 (the other joints at 0) and verified against the
    plant's Jacobian at `samples` random configurations to `tol` relative. Returns
    (position of q_j or None, A row-major, ((k, B_k, C_k) for the entries that vary)), or None
    when no such form reproduces the plant (then the lean path asks the plant)."""
    context = plant.CreateDefaultContext()
    ny = num_outputs

    def J_y(q):
        plant.SetPositions(context, q)
        return wrench_jacobian(context)[:, :ny].ravel()

    n = plant.num_positions()
    zero = J_y(np.zeros(n))
    scale = max(1.0, np.abs(zero).max())

    def snapped(a):  # round-off of the fit (e.g. cos(pi/2) = 6e-17) to exact zeros
        return np.where(np.abs(a) <= 1e-15 * scale, 0.0, a)

    candidates = [(None, zero, np.zeros_like(zero), np.zeros_like(zero))]
    for name in mechanism.joints:
        position = plant.GetJointByName(name).position_start()
        q = np.zeros(n)
        q[position] = 0.5 * np.pi
        J_plus = J_y(q)
        q[position] = -0.5 * np.pi
        J_minus = J_y(q)
        A = snapped(0.5 * (J_plus + J_minus))
        candidates.append((position, A, snapped(zero - A), snapped(0.5 * (J_plus - J_minus))))
    rng = np.random.default_rng(0)
    configurations = [rng.uniform(-np.pi, np.pi, n) for _ in range(samples)]
    references = [J_y(q) for q in configurations]
    for position, A, B, C in candidates:
        if all(
            np.abs(A + (0.0 if position is None else B * np.cos(q[position]) + C * np.sin(q[position])) - J).max()
            <= tol * max(1.0, np.abs(J).max())
            for q, J in zip(configurations, references)
        ):
            varying = tuple((k, float(B[k]), float(C[k])) for k in range(A.size) if B[k] != 0.0 or C[k] != 0.0)
            return (position if varying else None), tuple(A.tolist()), varying
    return None


def _passive_columns_vanish(plant, wrench_jacobian, num_outputs, samples=5) -> bool:
    """J_u = [J_y 0] at random configurations (the wrench acts above the passive joints)."""
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(samples):
        plant.SetPositions(context, rng.uniform(-1.0, 1.0, plant.num_positions()))
        if np.any(wrench_jacobian(context)[:, num_outputs:] != 0.0):
            return False
    return True


@TemplateSystem.define("PflController_", T_list=(float, AutoDiffXd))
def PflController_(T):
    class Impl(LeafSystem_[T]):
        """Standard PFL or PFL with coupling for a `Mechanism`.

        Input ports: `state` (q, v) and `reference` (q_ref, v_ref), each of size 2n; with
        `has_base_acceleration`, also `base_acceleration_W` (size 3: the suspension point's
        acceleration in the world, fed forward; unconnected, zero). Constructed with a constant
        `reference` (size 2n), the controller holds that set point itself, as Drake's LQR
        controllers hold their operating point, and has no `reference` input (the sampled
        update then asks no port for it) but a `reference` output that reports the set point
        (it depends on nothing: never recomputed, so a diagram can export the set point without
        a source system of its own, which would cost every integrator step its share of Drake's
        bookkeeping).
        Output port: `wrench` u (size n_u), in the yaw-free cable frame C: computed from
        the inputs (direct feedthrough) without `period`; with `period` [s], the wrench
        held since the last sample (the system's discrete state). With `period` and
        `thrusters` (a ThrustersConfig) also `thrust_command` (size thrusters.count): the
        allocation of that held u at its sample's state, held with it (the mixer).

        With `divergence_velocity` [rad/s] (and `period`), the sampled update (float) also tests
        the state it is given by the run's divergence rule (`checks.divergence_reason`: not
        finite, or a joint speed beyond +-divergence_velocity) and ends the simulation there
        (EventStatus.ReachedTermination, with the reason) instead of acting on it. Fed the
        plant's whole true state, that is the run's own test of each sample, at no call of its
        own: its compiled sample kernel reads the state anyway (`simulate.advance` then leaves
        the samples to it; builder.SampleWatch says when).

        The controller evaluates its model in one private plant context, so one instance
        serves one simulation at a time; parallel runs build their own diagrams.
        """

        def _construct(
            self,
            mechanism_name: str,
            params: PflControllerParams,
            period: float | None = None,
            thrusters=None,
            has_base_acceleration: bool = False,
            reference=None,
            divergence_velocity=None,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if divergence_velocity is not None and (period is None or not divergence_velocity > 0):
                raise ValueError(
                    "PflController: divergence_velocity needs a period (it is tested in the sampled update) "
                    f"and must be positive, got {divergence_velocity!r}"
                )
            self._divergence_velocity = None if divergence_velocity is None else float(divergence_velocity)
            if thrusters is not None and period is None:
                raise ValueError("PflController: thrusters (the mixer) need a period: it runs in the sampled update")
            if params.mode not in CONTROLLER_MODES:
                raise ValueError(f"controller.mode is {params.mode!r}; allowed values: " + ", ".join(CONTROLLER_MODES))
            if period is not None and not (math.isfinite(period) and period > 0):
                raise ValueError(f"PflController: period must be positive and finite, got {period!r}")
            self._mechanism_name = mechanism_name
            self._period = period
            self._has_base_acceleration = bool(has_base_acceleration)
            self._constant_reference = None if reference is None else np.array(reference, dtype=float)
            self._thrusters = copy.deepcopy(thrusters)
            if thrusters is not None:
                thrusters.check(Checker("thrusters config"))
            # The flight controller's mixer: the actuator's allocation, run in this update.
            self._allocation = None if thrusters is None else ThrustAllocation_[T](mechanism_name, thrusters)
            # A private copy: later edits of the caller's params must not reach this
            # system or its AutoDiffXd copies (which Linearize differentiates).
            self._params = params = copy.deepcopy(params)
            mechanism = get_mechanism(mechanism_name)
            self._mechanism = mechanism
            plant = make_plant(mechanism)
            self._plant = plant if T is float else plant.ToAutoDiffXd()
            self._plant_context = self._plant.CreateDefaultContext()
            self._wrench_jacobian = WrenchJacobian(self._plant, mechanism)
            n = self._plant.num_positions()
            self._n = n
            self._ny = mechanism.num_outputs
            self._nc = mechanism.num_passive
            if self._nc > self._ny:
                raise ValueError(
                    f"{mechanism_name}: {self._nc} passive joints but only {self._ny} "
                    "outputs; lambda_c G cannot be inverted"
                )
            gains = resolve_gains(params, mechanism)
            ny, nc = self._ny, self._nc
            # PD terms as matrices on the state error x~ = (q~, qdot~):
            #   K_y x~ = K_py y~ + K_dy ydot~,   K_c x~ = K_pc q_c~ + K_dc qdot_c~.
            self._K_y = np.zeros((ny, 2 * n))
            self._K_y[:, :ny] = np.diag(gains["Kpy"])
            self._K_y[:, n : n + ny] = np.diag(gains["Kdy"])
            self._K_c = np.zeros((nc, 2 * n))
            self._K_c[:, ny:n] = np.diag(gains["Kpc"])
            self._K_c[:, n + ny :] = np.diag(gains["Kdc"])
            # Position errors of the yaw joints are wrapped into [-pi, pi]: a yaw of
            # 2 pi - 0.2 is 0.2 rad from 0, not 6.08.
            self._wrap = np.array([mechanism.joints.index(j) for j in mechanism.wrapped_joints], dtype=int)
            self._coupling = params.mode == "pfl_c"
            self._compensation = params.compensation
            self._max_cond = params.max_condition_number
            # The lean path: float, J_u = [J_y 0] and block sizes it has a kernel for.
            self._lean = (
                T is float
                and (ny, nc) in ((3, 2), (1, 1))
                and _passive_columns_vanish(self._plant, self._wrench_jacobian, ny)
            )
            self._chain = None  # the compiled chain model's M and h (the lean path takes it up)
            self._sample = None  # the compiled sample kernel and its arguments (the lean path takes it up)
            if self._lean:
                self._setup_lean_path(gains)
            self._state_port = self.DeclareVectorInputPort("state", 2 * n)
            if self._constant_reference is None:
                self._reference_port = self.DeclareVectorInputPort("reference", 2 * n)
                self._x_ref = None
            else:
                x_ref = self._constant_reference
                if x_ref.shape != (2 * n,) or not np.isfinite(x_ref).all():
                    raise ValueError(
                        f"PflController: reference must be {2 * n} finite numbers (q_ref, v_ref), got {reference!r}"
                    )
                self._reference_port = None
                # As the port would give it: float64 (the kernels' type), or AutoDiffXd constants.
                self._x_ref = x_ref if T is float else np.array([AutoDiffXd(v) for v in x_ref], dtype=object)
            # Only when asked for (as Drake's InverseDynamicsController declares its reference
            # acceleration): the acceleration of the suspension point in the world (a crane's
            # trolley), fed forward as the uniform inertial field it makes (docs/crane.md);
            # unconnected, zero. Without it the sampled update asks no port whether it is fed.
            self._base_acceleration_port = (
                self.DeclareVectorInputPort("base_acceleration_W", 3) if has_base_acceleration else None
            )
            if period is None:
                # u depends on the two inputs only (not on time): the cached value is
                # reused between the publish and the discrete update of one sample time.
                self._wrench_port = self.DeclareVectorOutputPort(
                    "wrench",
                    ny,
                    self._CalcWrench,
                    prerequisites_of_calc={self.all_input_ports_ticket()},
                )
            else:
                self._wrench_index = self.DeclareDiscreteState(ny)  # zeros before t = 0
                if self._wrench_index != 0:  # the sampled update writes it as the first group
                    raise RuntimeError(f"PflController: the wrench is discrete group {self._wrench_index}, not 0")
                if self._allocation is not None:
                    self._thrust_command_index = self.DeclareDiscreteState(thrusters.count)  # zeros too
                self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=0.0, update=self._UpdateWrench)
                self._wrench_port = self.DeclareStateOutputPort("wrench", self._wrench_index)
            self._thrust_command_port = None
            if self._allocation is not None:
                self._thrust_command_port = self.DeclareStateOutputPort("thrust_command", self._thrust_command_index)
            # After `wrench` (output 0, as for a port-fed controller) and `thrust_command`.
            self._held_reference_port = (
                None
                if self._constant_reference is None
                else self.DeclareVectorOutputPort(
                    "reference", 2 * n, self._CalcHeldReference, prerequisites_of_calc={self.nothing_ticket()}
                )
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other._mechanism_name,
                other._params,
                other._period,
                other._thrusters,
                other._has_base_acceleration,
                other._constant_reference,
                other._divergence_velocity,
                converter=converter,
            )

        def get_state_input_port(self):
            return self._state_port

        def get_reference_input_port(self):
            """The `reference` input (q_ref, v_ref); a controller constructed with a constant
            reference has none."""
            if self._reference_port is None:
                raise RuntimeError(
                    "PflController: no reference input port; it holds the constant reference it was "
                    "constructed with (construct it with reference=None for the port)"
                )
            return self._reference_port

        def get_reference_output_port(self):
            """The `reference` output: the constant set point (q_ref, v_ref) this controller
            holds; a controller that reads its `reference` input has none."""
            if self._held_reference_port is None:
                raise RuntimeError(
                    "PflController: no reference output port; it reads its reference input "
                    "(construct it with a constant reference= for the held set point and its output)"
                )
            return self._held_reference_port

        def divergence_velocity(self) -> float | None:
            """The divergence bound [rad/s] the sampled update tests each state against (it then
            ends the simulation), or None."""
            return self._divergence_velocity

        def constant_reference(self):
            """The constant reference (q_ref, v_ref) this controller holds, or None if it reads
            its `reference` input."""
            return None if self._constant_reference is None else self._constant_reference.copy()

        def get_wrench_output_port(self):
            return self._wrench_port

        def get_base_acceleration_input_port(self):
            """The `base_acceleration_W` input (a_W of the suspension point [m/s^2]); only a
            controller built with has_base_acceleration=True has one."""
            if self._base_acceleration_port is None:
                raise RuntimeError(
                    "PflController: no base_acceleration_W input port; construct it with "
                    "has_base_acceleration=True (the builder does for crane.feed_forward: true)"
                )
            return self._base_acceleration_port

        def get_thrust_command_output_port(self):
            """The mixer's held thrust commands [N] (None without `thrusters`)."""
            return self._thrust_command_port

        def get_thrust_allocation(self):
            """The mixer's `ThrustAllocation` (None without `thrusters`): not in any diagram,
            it computes `thrust_command` in this controller's update."""
            return self._allocation

        def evaluates_lean(self) -> bool:
            """True if `CalcWrench` takes the lean float path (else the expressions)."""
            return self._lean

        def period(self) -> float | None:
            """The hold's period [s], or None (direct feedthrough)."""
            return self._period

        def CalcWrench(self, x, x_ref, a_W=None):
            """u for the state x = (q, v) and reference x_ref = (q_ref, v_ref), and the
            suspension point's acceleration a_W in the world (None: fixed)."""
            if self._lean:
                return self._calc_wrench_lean(x, x_ref, a_W)
            return self._calc_wrench_expressions(x, x_ref, a_W)

        def _base_acceleration_term(self, a_W):
            """tau_a, the generalized force of the uniform inertial field -a_W (a moving base
            acts as gravity g - a_W): -m J_com^T a_W, at the model context's state."""
            return base_acceleration_generalized_forces(self._plant, self._plant_context, a_W)

        def _calc_wrench_expressions(self, x, x_ref, a_W=None):
            """The equations as written (any scalar type)."""
            ny, nc = self._ny, self._nc
            plant, context = self._plant, self._plant_context
            x_err = x - x_ref  # (y~, q_c~, ydot~, qdot_c~)
            if T is float and not np.isfinite(x_err).all():
                raise self._non_finite_input(x, x_ref)
            if self._wrap.size:
                e = x_err[self._wrap]
                e_value = e if T is float else ExtractValue(e).ravel()
                x_err[self._wrap] = e - _TWO_PI * np.round(e_value / _TWO_PI)
            plant.SetPositionsAndVelocities(context, x)
            Minv = drake_inv(plant.CalcMassMatrix(context))
            Minv_JT = Minv @ self._wrench_jacobian(context).T
            Lambda_y = self._inv_checked(Minv_JT[:ny], _LAMBDA_Y_NAME, _LAMBDA_Y_HINT, x)
            lambda_c = Minv_JT[ny:]  # eq:extract
            G = Lambda_y[:, :nc]  # eq:u_2
            pd_y = -(self._K_y @ x_err)  # -K_dy ydot~ - K_py y~
            pd_c = -(self._K_c @ x_err)  # -K_dc qdot_c~ - K_pc q_c~
            if self._compensation:
                # M^-1 (C(q, qdot) qdot + g(q)); Drake's gravity generalized force is -g.
                h = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
                if a_W is not None:
                    h = h - self._base_acceleration_term(a_W)  # gravity g - a_W (docs/crane.md)
                Minv_h = Minv @ h
                mu_rho_y = Lambda_y @ Minv_h[:ny]  # mu_y + rho_y, eq:dyn_y_pd+_var
                mu_rho_c = Minv_h[ny:]  # mu_c + rho_c, eq:extract
                R = mu_rho_y + pd_y  # eq:u_2
                rhs_c = mu_rho_c + pd_c
            else:  # the experiments' law: mu and rho dropped
                R, rhs_c = pd_y, pd_c
            lambda_c_G_inv = self._inv_checked(lambda_c @ G, _LAMBDA_C_G_NAME, _LAMBDA_C_G_HINT, x)
            v_a = lambda_c_G_inv @ (rhs_c - lambda_c @ R)  # eq:qa_ref
            if self._coupling:
                v_a = v_a + lambda_c_G_inv @ (lambda_c @ pd_y)  # eq:qa_ref_bar
            u = G @ v_a + R  # u:proposed
            if T is float and not np.isfinite(u).all():
                raise self._non_finite_wrench(u, x, x_ref)
            return u

        def _inv_checked(self, A, name, hint, x):
            A_inv = drake_inv(A)
            if T is float:
                values, values_inv = A, A_inv
            else:
                values, values_inv = ExtractValue(A), ExtractValue(A_inv)
            cond = np.abs(values).sum(axis=0).max() * np.abs(values_inv).sum(axis=0).max()
            if not cond <= self._max_cond:
                q = x[: self._n] if T is float else ExtractValue(x[: self._n])
                raise _ill_conditioned(name, hint, cond, self._max_cond, q)
            return A_inv

        def _non_finite_input(self, x, x_ref):
            return ControllerError(f"PflController: non-finite state x = {x} or reference x_ref = {x_ref}")

        def _non_finite_wrench(self, u, x, x_ref):
            return ControllerError(f"PflController: non-finite wrench {u} at x = {x}, x_ref = {x_ref}")

        def _setup_lean_path(self, gains):
            plant = self._plant
            ny, n = self._ny, self._n
            self._platform_frame = plant.GetBodyByName(PLATFORM_BODY).body_frame()
            self._wrench_frame = plant.GetFrameByName(WRENCH_FRAME)
            self._world_frame = plant.world_frame()
            self._p_PoPo_P = np.zeros(3)
            self._jacobian_rows = list(self._mechanism.jacobian_rows)
            # The gains as one tuple of Python floats: Kpy, Kdy, Kpc, Kdc.
            self._gain_floats = tuple(float(k) for name in ("Kpy", "Kdy", "Kpc", "Kdc") for k in gains[name].tolist())
            self._wrap_list = self._wrap.tolist()
            # h = C qdot - tau_g in one inverse-dynamics pass (vdot = 0, the applied forces
            # being the force elements' = gravity's), valid while gravity is the plant's only
            # force element and no joint is damped; else CalcBiasTerm - gravity.
            self._forces = MultibodyForces(plant)
            self._zero_vdot = np.zeros(plant.num_velocities())
            self._h_by_inverse_dynamics = plant.num_force_elements() == 1 and not any(
                np.any(plant.get_joint(i).default_damping_vector()) for i in plant.GetJointIndices()
            )
            self._zeros_n = [0.0] * n
            # J_y in closed form, A + B cos(q_j) + C sin(q_j) for one joint j (or constant),
            # when that form reproduces the plant's Jacobian (checked here); else the plant's.
            self._jacobian_fit = _fit_output_jacobian(plant, self._wrench_jacobian, self._mechanism, ny)
            self._lean_kernel = {(3, 2): self._lean_3_2, (1, 1): self._lean_1_1}[(ny, self._nc)]
            # The compiled kernel (3, 2) needs the fitted J_y(q_j) and the state error's yaw
            # wraps among the positions. It is taken up after COMPILE_AFTER_CALLS calls (a short
            # run never pays numba's import and the kernel's load), or by `use_compiled_kernel`.
            self._compiled = None
            self._chain = None  # the compiled chain model's M and h, taken up with the kernel
            self._sample = None  # the compiled sample kernel and its arguments (`_take_up_sample_kernel`)
            fit = self._jacobian_fit
            self._compile_countdown = (
                compiled.Countdown(COMPILE_AFTER_CALLS)
                if (ny, self._nc) == (3, 2)
                and fit is not None
                and fit[0] is not None
                and all(i < n for i in self._wrap_list)
                else None
            )

        def use_compiled_kernel(self) -> bool:
            """Takes up the compiled kernel now (numba: compiled, or loaded from its cache) if
            this controller can use one; True if it does (see `evaluates_compiled`)."""
            if self._lean and self._compile_countdown is not None:
                self._compile_countdown = None
                kernel = compiled_kernel_3_2()
                if kernel is not None:
                    position, A, varying = self._jacobian_fit
                    jacobian = np.zeros((3, 9))
                    jacobian[0] = A
                    for k, b, d in varying:
                        jacobian[1, k], jacobian[2, k] = b, d
                    self._compiled_args = (
                        position,
                        jacobian,
                        np.array(self._gain_floats),
                        np.array(self._wrap_list, dtype=np.int64),
                        self._coupling,
                        float(self._max_cond),
                    )
                    self._zeros_h = np.zeros(self._n)
                    self._compiled = kernel
                    self._chain = self._verified_chain_model()
                    # The chain model's M and h are written into these at every call (no new arrays).
                    self._mass_bias_out = (np.empty((self._n, self._n)), np.empty(self._n))
                    if self._chain is not None:
                        self._take_up_sample_kernel()
            return self.evaluates_compiled()

        # Seeded states near seeded references at which the sample kernel is checked against its
        # parts called one by one (as `_calc_wrench_compiled` and the allocation do), to the bit:
        # SAMPLE_VERIFY_STATES of each kind (`_sample_verify_states`).
        SAMPLE_VERIFY_STATES = 4

        def _sample_verify_states(self):
            """(x, x_ref) pairs that take the parts down each of their branches whatever the
            gains: errors small enough for an exact (feasible) allocation, moderate ones, joint
            speeds of tens of rad/s (wrenches beyond the thrusters': the scaled allocation), yaw
            errors beyond pi (the wrap) and yaw rates of hundreds of rad/s (a torque beyond the
            thrusters': the clamp); each kind SAMPLE_VERIFY_STATES times, seeded."""
            rng, n = np.random.default_rng(1), self._n
            for kind in ("small", "moderate", "fast", "wrapped", "spinning"):
                for _ in range(self.SAMPLE_VERIFY_STATES):
                    x_ref = np.concatenate([rng.uniform(-0.5, 0.5, n), np.zeros(n)])
                    x = x_ref + rng.normal(0.0, 0.002 if kind == "small" else 0.2, 2 * n)
                    if kind == "fast":
                        x[n:] = rng.normal(0.0, 20.0, n)
                    for i in self._wrap_list:  # the yaw positions
                        if kind == "wrapped":
                            x[i] = x_ref[i] + rng.choice((-1.0, 1.0)) * rng.uniform(math.pi + 0.2, 2.0 * math.pi)
                        elif kind == "spinning":
                            x[n + i] = rng.choice((-1.0, 1.0)) * rng.uniform(300.0, 600.0)
                    yield x, x_ref

        def _take_up_sample_kernel(self):
            """The periodic update's common case in one compiled call (`_sample_kernel`): M and h,
            the law and, when the allocation has its compiled closed form (taken up now too), the
            thrusts. Kept in `_sample` only if it gives the same floats as its parts at the
            states of `_sample_verify_states`, which reach each branch of the parts (a stale numba
            cache of it, which does not see an edit of the parts' modules, shows there when the
            edit changes a result in any of those branches); else, with a warning, the update
            calls the parts."""
            kernel = compiled_sample_kernel()
            if kernel is None:
                return
            allocation = self._allocation
            allocates = allocation is not None and allocation.use_compiled_kernel()
            thrusts = allocation.compiled_kernel_arguments() if allocates else None
            chain, (M, h) = self._chain, self._mass_bias_out
            floats, ints = _pack_sample_arguments(
                chain.chain, chain.g_W, self._compensation, self._compiled_args, thrusts
            )
            no_thrusts = np.zeros(0)
            acted = 0
            for x, x_ref in self._sample_verify_states():
                u_parts, f_parts = np.full(3, math.nan), np.full(4 if allocates else 0, math.nan)
                ok = self._compiled(*self._kernel_arguments(x, x_ref), u_parts)
                if ok and allocates:
                    allocation.CalcThrustCommandFloats(u_parts, x, out=f_parts)
                u, f = np.full(3, math.nan), np.full(f_parts.size, math.nan)
                x_view = x.copy()
                x_view.setflags(write=False)  # as the update passes it: a read-only view of the input
                same = kernel(x_view, x_ref, floats, ints, M, h, u, f if allocates else no_thrusts) == ok and (
                    not ok or (u.tobytes() == u_parts.tobytes() and f.tobytes() == f_parts.tobytes())
                )
                if not same:
                    warnings.warn(
                        "PflController: the compiled sample kernel differs from its parts (a stale numba cache? "
                        "clear numba's cache of drake_pfl: drake_pfl/systems/__pycache__, or NUMBA_CACHE_DIR); "
                        "calling them one by one",
                        stacklevel=2,
                    )
                    return
                acted += ok
            if acted:
                if self._divergence_velocity is not None:  # checked above with none: it refuses nothing then
                    floats[_SF_V_MAX] = self._divergence_velocity
                thrusts = self._thrust_command_index if allocates else None
                self._sample = (kernel, floats, ints, M, h, thrusts, no_thrusts)

        def _kernel_arguments(self, x, x_ref):
            """The law kernel's arguments but u at (x, x_ref) on the chain model (new M, h arrays)."""
            M, h = self._chain.mass_and_bias(x)
            position, jacobian, gains, wrap, coupling, max_cond = self._compiled_args
            h_law = h if self._compensation else self._zeros_h
            return M, h_law, x, x_ref, x.item(position), jacobian, gains, wrap, coupling, max_cond

        # Random states at which the chain model's M and h are checked against the plant's when
        # the compiled kernel is taken up, and the largest difference allowed, relative to the
        # largest entry of the plant's M and 1 + that of its h.
        CHAIN_VERIFY_STATES = 8
        CHAIN_VERIFY_TOLERANCE = 1e-12

        def _verified_chain_model(self):
            """The plant's M and h = C qdot - tau_g as one compiled function of its chain
            (drake_pfl/systems/chain_model.py), when it equals the plant's at
            CHAIN_VERIFY_STATES random states (seeded); else None (the plant's calls stay)."""
            plant, context = self._plant, self._plant_context
            chain = ChainModel.from_plant(plant)
            if chain is None or not chain.use_compiled_kernel():
                return None
            rng = np.random.default_rng(0)
            for i in range(self.CHAIN_VERIFY_STATES):
                x = rng.uniform(-math.pi, math.pi, 2 * self._n)
                # every other state with a base acceleration: h - tau_a against the field g - a_W
                a_W = rng.uniform(-3.0, 3.0, 3) if i % 2 else None
                plant.SetPositionsAndVelocities(context, x)
                M = plant.CalcMassMatrix(context)
                h = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
                if a_W is None:
                    M_chain, h_chain = chain.mass_and_bias(x)
                else:
                    h = h - self._base_acceleration_term(a_W)
                    M_chain, h_chain = chain.mass_and_bias(x, chain.g_W - a_W)
                M_far = np.abs(M_chain - M).max() / np.abs(M).max()
                h_far = np.abs(h_chain - h).max() / (1.0 + np.abs(h).max())
                if not (M_far <= self.CHAIN_VERIFY_TOLERANCE and h_far <= self.CHAIN_VERIFY_TOLERANCE):  # NaN fails
                    return None
            return chain

        def evaluates_chain_model(self) -> bool:
            """True if the compiled path takes M and h from the compiled chain model instead of
            the plant (with a base acceleration fed too: the field g - a_W)."""
            return self.evaluates_compiled() and self._chain is not None

        def output_jacobian(self, x) -> list[float]:
            """J_y (n_y x n_y, row-major Python floats) at the state x, as the lean path uses
            it: the closed form `_fit_output_jacobian` found, or the plant's (float only)."""
            self._plant.SetPositionsAndVelocities(self._plant_context, np.asarray(x, dtype=float))
            return self._output_jacobian(np.asarray(x, dtype=float))

        def _output_jacobian(self, x):
            fit = self._jacobian_fit
            if fit is not None:
                position, A, varying = fit
                if position is None:
                    return list(A)
                q = x.item(position)
                c, s = math.cos(q), math.sin(q)
                J = list(A)
                for k, b, d in varying:
                    J[k] += b * c + d * s
                return J
            ny = self._ny
            J = self._plant.CalcJacobianSpatialVelocity(
                self._plant_context,
                JacobianWrtVariable.kV,
                self._platform_frame,
                self._p_PoPo_P,
                self._world_frame,
                self._wrench_frame,
            ).tolist()
            return [value for r in self._jacobian_rows for value in J[r][:ny]]

        def kernel_countdown(self):
            """The countdown to this controller's kernel take-up (`compiled.Countdown`: its
            calls left), or None if it has taken it up or has none to take."""
            return self._compile_countdown if self._lean else None

        def evaluates_compiled(self) -> bool:
            """True if the lean path runs the compiled kernel (numba) in the common case (from
            the COMPILE_AFTER_CALLS-th call on, or after `use_compiled_kernel`)."""
            return self._lean and self._compiled is not None

        def _calc_wrench_compiled(self, x, x_ref, a_W=None, out=None):
            """The lean path's compiled kernel; the Python lean path whenever the kernel does
            not vouch for its wrench (a refusal, a non-finite value: the same decisions).
            `out`: a contiguous float64 array (3,) for the kernel to write the wrench into (and
            return), in place of a new one (unchecked: the compiled kernel writes u[0..2]); the
            Python path returns its own."""
            if not math.isfinite(sum(x.tolist())):  # the plant refuses a non-finite state
                return self._calc_wrench_python(x, x_ref, a_W)
            chain = self._chain
            if chain is not None:  # M and h from the compiled chain model
                if a_W is None:  # into the kept buffers (every sample)
                    M, h = chain.mass_and_bias(x, out=self._mass_bias_out)
                else:  # a moving base acts as gravity g - a_W (docs/crane.md)
                    M, h = chain.mass_and_bias(x, chain.g_W - a_W)
                if not self._compensation:
                    h = self._zeros_h
            else:
                plant, context = self._plant, self._plant_context
                plant.SetPositionsAndVelocities(context, x)
                M = plant.CalcMassMatrix(context)
                if self._compensation:
                    if self._h_by_inverse_dynamics:
                        plant.CalcForceElementsContribution(context, self._forces)
                        h = plant.CalcInverseDynamics(context, self._zero_vdot, self._forces)
                    else:
                        h = plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)
                    if a_W is not None:  # gravity g - a_W (docs/crane.md)
                        h = h - self._base_acceleration_term(a_W)
                else:
                    h = self._zeros_h
            position, jacobian, gains, wrap, coupling, max_cond = self._compiled_args
            u = np.empty(3) if out is None else out
            if self._compiled(M, h, x, x_ref, x.item(position), jacobian, gains, wrap, coupling, max_cond, u):
                return u
            return self._calc_wrench_python(x, x_ref, a_W)

        def _calc_wrench_lean(self, x, x_ref, a_W=None):
            if self._compiled is not None:
                return self._calc_wrench_compiled(x, x_ref, a_W)
            countdown = self._compile_countdown
            if countdown is not None and countdown.due() and self.use_compiled_kernel():
                return self._calc_wrench_compiled(x, x_ref, a_W)
            return self._calc_wrench_python(x, x_ref, a_W)

        def _calc_wrench_python(self, x, x_ref, a_W=None):
            """The same law by block elimination in Python floats (module docstring);
            T is float and J_u = [J_y 0] only."""
            plant, context = self._plant, self._plant_context
            e = (x - x_ref).tolist()  # (y~, q_c~, ydot~, qdot_c~)
            if not math.isfinite(sum(e)) and not all(map(math.isfinite, e)):
                raise self._non_finite_input(x, x_ref)
            for i in self._wrap_list:
                e[i] -= _TWO_PI * round(e[i] / _TWO_PI)
            plant.SetPositionsAndVelocities(context, x)
            M = plant.CalcMassMatrix(context).tolist()
            J_y = self._output_jacobian(x)
            if self._compensation:
                # h = C(q, qdot) qdot + g(q); Drake's gravity generalized force is -g.
                if self._h_by_inverse_dynamics:
                    plant.CalcForceElementsContribution(context, self._forces)
                    h = plant.CalcInverseDynamics(context, self._zero_vdot, self._forces).tolist()
                else:
                    h = (plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context)).tolist()
                if a_W is not None:  # gravity g - a_W (docs/crane.md)
                    h = [hi - ti for hi, ti in zip(h, self._base_acceleration_term(a_W).tolist())]
            else:  # the experiments' law: mu and rho dropped
                h = self._zeros_n
            u = self._lean_kernel(M, J_y, h, e, x)
            if not math.isfinite(sum(u)) and not all(map(math.isfinite, u)):
                raise self._non_finite_wrench(np.array(u), x, x_ref)
            return np.array(u)

        def _lean_3_2(self, M, J_y, h, e, x):
            """u for n_y = 3 outputs and n_c = 2 passive joints, from M (rows), J_y (row-major),
            h = C qdot + g and the state error e. With P = M_cc^-1 M_cy and S = M_yy - M_yc P:
                Lambda_y^-1 = S^-1 J_y^T,  Lambda_y = J_y^-T S,  lambda_c G = -P [I 0]^T,
                v_a = (lambda_c G)^-1 (M_cc^-1 h_c + pd_c [+ P Lambda_y^-1 pd_y: pfl_s]),
                u   = J_y^-T (S [v_a; 0] + h_y - M_yc M_cc^-1 h_c) + pd_y,
            which is the module docstring's law with mu, rho, lambda_c and R substituted
            (the coupling term of eq:qa_ref_bar cancels lambda_c's part of eq:qa_ref).
            Everything is unrolled into Python float arithmetic (no calls, no arrays)."""
            e0, e1, e2, e3, e4, e5, e6, e7, e8, e9 = e
            kp0, kp1, kp2, kd0, kd1, kd2, kc0, kc1, kdc0, kdc1 = self._gain_floats
            # -K_dy ydot~ - K_py y~ and -K_dc qdot_c~ - K_pc q_c~
            y0, y1, y2 = -(kp0 * e0 + kd0 * e5), -(kp1 * e1 + kd1 * e6), -(kp2 * e2 + kd2 * e7)
            pc0, pc1 = -(kc0 * e3 + kdc0 * e8), -(kc1 * e4 + kdc1 * e9)
            (
                (m00, m01, m02, m03, m04),
                (m10, m11, m12, m13, m14),
                (m20, m21, m22, m23, m24),
                (m30, m31, m32, m33, m34),
                (m40, m41, m42, m43, m44),
            ) = M
            # M_cc^-1; M is positive definite, a singular M_cc (a broken model) gives NaN,
            # refused below.
            det = m33 * m44 - m34 * m43
            r = 1.0 / det if det != 0.0 else math.nan
            i00, i01, i10, i11 = m44 * r, -m34 * r, -m43 * r, m33 * r
            # P = M_cc^-1 M_cy (2 x 3) and the Schur complement S = M_yy - M_yc P
            p00, p01, p02 = i00 * m30 + i01 * m40, i00 * m31 + i01 * m41, i00 * m32 + i01 * m42
            p10, p11, p12 = i10 * m30 + i11 * m40, i10 * m31 + i11 * m41, i10 * m32 + i11 * m42
            s0, s1, s2 = m00 - m03 * p00 - m04 * p10, m01 - m03 * p01 - m04 * p11, m02 - m03 * p02 - m04 * p12
            s3, s4, s5 = m10 - m13 * p00 - m14 * p10, m11 - m13 * p01 - m14 * p11, m12 - m13 * p02 - m14 * p12
            s6, s7, s8 = m20 - m23 * p00 - m24 * p10, m21 - m23 * p01 - m24 * p11, m22 - m23 * p02 - m24 * p12
            # J_y^-1 = (k0 .. k8) and S^-1 by their adjugates.
            j0, j1, j2, j3, j4, j5, j6, j7, j8 = J_y
            a0, a3, a6 = j4 * j8 - j5 * j7, j5 * j6 - j3 * j8, j3 * j7 - j4 * j6
            det_J = j0 * a0 + j1 * a3 + j2 * a6
            a0, a3, a6 = s4 * s8 - s5 * s7, s5 * s6 - s3 * s8, s3 * s7 - s4 * s6
            det_S = s0 * a0 + s1 * a3 + s2 * a6
            Lambda_y_inv = None
            if det_J == 0.0 or det_S == 0.0:
                cond = math.inf
            else:
                r = 1.0 / det_J
                k0, k1, k2 = (j4 * j8 - j5 * j7) * r, (j2 * j7 - j1 * j8) * r, (j1 * j5 - j2 * j4) * r
                k3, k4, k5 = (j5 * j6 - j3 * j8) * r, (j0 * j8 - j2 * j6) * r, (j2 * j3 - j0 * j5) * r
                k6, k7, k8 = (j3 * j7 - j4 * j6) * r, (j1 * j6 - j0 * j7) * r, (j0 * j4 - j1 * j3) * r
                r = 1.0 / det_S
                t0, t1, t2 = a0 * r, (s2 * s7 - s1 * s8) * r, (s1 * s5 - s2 * s4) * r
                t3, t4, t5 = a3 * r, (s0 * s8 - s2 * s6) * r, (s2 * s3 - s0 * s5) * r
                t6, t7, t8 = a6 * r, (s1 * s6 - s0 * s7) * r, (s0 * s4 - s1 * s3) * r
                # cond_1(Lambda_y^-1) = |S^-1 J_y^T|_1 |J_y^-T S|_1 <= |S^-1|_1 |J_y|_inf |J_y^-1|_inf |S|_1:
                # the exact figure only when this bound does not already clear the threshold.
                cond = (
                    max(abs(t0) + abs(t3) + abs(t6), abs(t1) + abs(t4) + abs(t7), abs(t2) + abs(t5) + abs(t8))
                    * max(abs(j0) + abs(j1) + abs(j2), abs(j3) + abs(j4) + abs(j5), abs(j6) + abs(j7) + abs(j8))
                    * max(abs(k0) + abs(k1) + abs(k2), abs(k3) + abs(k4) + abs(k5), abs(k6) + abs(k7) + abs(k8))
                    * max(abs(s0) + abs(s3) + abs(s6), abs(s1) + abs(s4) + abs(s7), abs(s2) + abs(s5) + abs(s8))
                )
                if not cond <= self._max_cond:
                    S_inv, S = (t0, t1, t2, t3, t4, t5, t6, t7, t8), (s0, s1, s2, s3, s4, s5, s6, s7, s8)
                    Lambda_y_inv = _mul3(S_inv, (j0, j3, j6, j1, j4, j7, j2, j5, j8))
                    cond = _norm1_3(Lambda_y_inv) * _norm1_3(_mul3((k0, k3, k6, k1, k4, k7, k2, k5, k8), S))
            self._check_condition(cond, _LAMBDA_Y_NAME, _LAMBDA_Y_HINT, x)
            # lambda_c G = -P [I 0]^T and its inverse (g00 .. g11)
            a, b, c, d = -p00, -p01, -p10, -p11
            det = a * d - b * c
            if det == 0.0:
                cond = math.inf
            else:
                r = 1.0 / det
                g00, g01, g10, g11 = d * r, -b * r, -c * r, a * r
                cond = max(abs(a) + abs(c), abs(b) + abs(d)) * max(abs(g00) + abs(g10), abs(g01) + abs(g11))
            self._check_condition(cond, _LAMBDA_C_G_NAME, _LAMBDA_C_G_HINT, x)
            h0, h1, h2, h3, h4 = h
            c0, c1 = i00 * h3 + i01 * h4, i10 * h3 + i11 * h4  # M_cc^-1 h_c
            w0, w1 = c0 + pc0, c1 + pc1
            if not self._coupling:  # + P Lambda_y^-1 pd_y, Lambda_y^-1 = S^-1 J_y^T
                if Lambda_y_inv is None:
                    Lambda_y_inv = _mul3((t0, t1, t2, t3, t4, t5, t6, t7, t8), (j0, j3, j6, j1, j4, j7, j2, j5, j8))
                l0, l1, l2, l3, l4, l5, l6, l7, l8 = Lambda_y_inv
                a0, a1, a2 = l0 * y0 + l1 * y1 + l2 * y2, l3 * y0 + l4 * y1 + l5 * y2, l6 * y0 + l7 * y1 + l8 * y2
                w0 += p00 * a0 + p01 * a1 + p02 * a2
                w1 += p10 * a0 + p11 * a1 + p12 * a2
            v0, v1 = g00 * w0 + g01 * w1, g10 * w0 + g11 * w1  # v_a (eq:qa_ref, eq:qa_ref_bar)
            b0 = s0 * v0 + s1 * v1 + h0 - m03 * c0 - m04 * c1
            b1 = s3 * v0 + s4 * v1 + h1 - m13 * c0 - m14 * c1
            b2 = s6 * v0 + s7 * v1 + h2 - m23 * c0 - m24 * c1
            # u = J_y^-T b + pd_y (u:proposed)
            return [
                k0 * b0 + k3 * b1 + k6 * b2 + y0,
                k1 * b0 + k4 * b1 + k7 * b2 + y1,
                k2 * b0 + k5 * b1 + k8 * b2 + y2,
            ]

        def _lean_1_1(self, M, J_y, h, e, x):
            """`_lean_3_2` for one output and one passive joint (scalars)."""
            kp, kd, kpc, kdc = self._gain_floats
            e0, e1, e2, e3 = e
            pd_y, pd_c = -(kp * e0 + kd * e2), -(kpc * e1 + kdc * e3)
            (m00, m01), (m10, m11) = M
            p = m10 / m11 if m11 != 0.0 else math.nan  # P = M_cc^-1 M_cy
            s = m00 - m01 * p  # S
            j = J_y[0]
            Lambda_y_inv = j / s if s != 0.0 else math.inf
            cond = abs(Lambda_y_inv) * abs(1.0 / Lambda_y_inv) if Lambda_y_inv != 0.0 else math.inf
            self._check_condition(cond, _LAMBDA_Y_NAME, _LAMBDA_Y_HINT, x)
            cond = abs(p) * abs(1.0 / p) if p != 0.0 else math.inf  # lambda_c G = -p
            self._check_condition(cond, _LAMBDA_C_G_NAME, _LAMBDA_C_G_HINT, x)
            c = h[1] / m11  # M_cc^-1 h_c
            w = c + pd_c
            if not self._coupling:
                w += p * Lambda_y_inv * pd_y
            v = -w / p  # v_a = (lambda_c G)^-1 w
            return [(s * v + h[0] - m01 * c) / j + pd_y]

        def _check_condition(self, cond, name, hint, x):
            if not cond <= self._max_cond:
                raise _ill_conditioned(name, hint, cond, self._max_cond, x[: self._n])

        def _base_acceleration(self, context):
            port = self._base_acceleration_port
            return port.Eval(context) if port is not None and port.HasValue(context) else None

        def _CalcWrench(self, context, output):
            x = self._state_port.Eval(context)
            x_ref = self._x_ref if self._reference_port is None else self._reference_port.Eval(context)
            output.SetFromVector(self.CalcWrench(x, x_ref, self._base_acceleration(context)))

        def _CalcHeldReference(self, context, output):
            output.SetFromVector(self._x_ref)

        def _UpdateWrench(self, context, discrete_state):
            sample = self._sample
            # No call at all when the port is not declared.
            a_W = None if self._base_acceleration_port is None else self._base_acceleration(context)
            if sample is not None and a_W is None:
                # The common case (every sample once the kernels are taken up), in the fewest
                # calls: the state input's value as a read-only view (no copy; the kernel only
                # reads it), the kernel writing into the new state's own vectors (group 0 is
                # the wrench, `thrusts` the thrust commands' group or None).
                kernel, floats, ints, M, h, thrusts, no_thrusts = sample
                x = self._state_port.EvalBasicVector(context).get_value()
                x_ref = self._x_ref if self._reference_port is None else self._reference_port.Eval(context)
                u = discrete_state.get_mutable_value()
                if thrusts is not None:
                    if kernel(x, x_ref, floats, ints, M, h, u, discrete_state.get_mutable_value(thrusts)):
                        return
                elif kernel(x, x_ref, floats, ints, M, h, u, no_thrusts):
                    if self._allocation is not None:  # thrusts the kernel does not make (a QP)
                        self._allocation.CalcThrustCommandFloats(
                            u, x, out=discrete_state.get_mutable_value(self._thrust_command_index)
                        )
                    return
                # Refused, not finite or past the divergence bound: the steps below decide (on a
                # copy of the state, the type the other kernels take).
            x = self._state_port.Eval(context)
            if self._divergence_velocity is not None and T is float:
                reason = divergence_reason(x, context.get_time(), self._divergence_velocity, self._n)
                if reason:
                    return EventStatus.ReachedTermination(self, f"diverged: {reason}")
            x_ref = self._x_ref if self._reference_port is None else self._reference_port.Eval(context)
            if self._chain is not None and a_W is None:  # compiled (the kernel refused, or is not taken up)
                # The kernels write into the new state's own vectors (float arrays in place).
                u = discrete_state.get_mutable_value(self._wrench_index)
                w = self._calc_wrench_compiled(x, x_ref, out=u)
                if w is not u:  # the Python path's wrench
                    u[:] = w
                if self._allocation is not None:  # x and u are float64 arrays: the unchecked float path
                    self._allocation.CalcThrustCommandFloats(
                        u, x, out=discrete_state.get_mutable_value(self._thrust_command_index)
                    )
                return
            u = self.CalcWrench(x, x_ref, a_W)
            discrete_state.set_value(self._wrench_index, u)
            if self._allocation is not None:
                if T is float:
                    self._allocation.CalcThrustCommand(
                        u, x, out=discrete_state.get_mutable_value(self._thrust_command_index)
                    )
                else:
                    discrete_state.set_value(self._thrust_command_index, self._allocation.CalcThrustCommand(u, x))

    return Impl


PflController = PflController_[None]
