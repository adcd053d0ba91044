"""ChainModel: the estimator's model, xdot = f(x, u) and y = h(x, u), as one compiled function of
the joint chain, for the EKF's float path (its Jacobians stay on Drake's AutoDiffXd model).

The StateEstimator's model is a Drake diagram (the nominal plant, the ideal actuation, the
noise-free IMUs): each evaluation through it costs about 25 us of binding calls and cache
traffic, three of them per sample. This is the same physics read from that diagram's plant and
written as plain loops over the chain (`_model_kernel`), compiled by numba
(drake_pfl/systems/compiled.py):

- the chain, by joint (welds, revolute and prismatic joints: their fixed frames, axes,
  coordinate indices and damping) with each body's mass, centre of mass and rotational inertia
  about it, all from the plant's defaults (the estimator's model context is the default one);
- the kinematics from the world out (X_WB, the origin's velocity and the angular velocity, and
  the accelerations at zero joint acceleration), the Jacobians J_vBcm and J_w of each body,
  M = sum m J_vBcm^T J_vBcm + J_w^T I_W J_w and the generalized forces of gravity, of the
  velocity terms (-J^T of each body's bias momentum rate), of the joints' damping and of the
  actuation (Drake's `Propeller` semantics: force thrust_ratio u_i along +z_P at P's origin,
  moment moment_ratio u_i about +z_P), and vdot = M^-1 tau by Cholesky; qdot = v (revolute and
  prismatic joints);
- the sensors as Drake's: an accelerometer reads R_SW (a_WS - g_W), a gyroscope R_SW w_WB, the
  magnetometer (an accelerometer at rest whose "gravity" is -m_W) R_SW m_W.

The estimator's prediction (Heun's step, two evaluations of f) and its reading h at the result
run as one compiled call too (`_predict_kernel`, `ChainModel.predict`): one call from Python per
sample instead of three, the same floats.

The same table and the same pose and Jacobian passes (`_link_poses`, `_body_jacobians`) give the
wind's aerodynamic drag as generalized forces (`drag_kernel`, for drake_pfl/systems/wind.py), from
a kinematics-only table (`chain_table(plant, dynamics=False)`: joints only, any force elements).

`ChainModel.from_plant` returns None for a model it cannot write this way (another joint
type, a force element other than gravity, a sensor it does not know); the estimator then stays
on the diagram. The estimator also checks a ChainModel against the diagram at construction
(`StateEstimator.CHAIN_VERIFY_STATES` random states and wrenches) and keeps the diagram when
they differ by more than its tolerance.
"""

import math

import numpy as np
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex

from drake_pfl.systems import compiled
from drake_pfl.systems.sensors import BODY_OF_IMU, SensorsConfig, measurement_channels

# The chain table, one row per link (row 0 the world), float64 columns (indices held as floats):
_PARENT, _KIND, _Q, _V = 0, 1, 2, 3  # the parent link, the joint's kind, its indices in q and v
_X_PF = 4  # 12 columns: R_PF row-major, then p_PF (a weld's whole X_PB)
_X_MB = 16  # 12 columns: R_MB row-major, then p_MB
_AXIS = 28  # 3 columns: the joint's axis in F (and M)
_DAMPING = 31  # the joint's viscous damping [N m s or N s]
_MASS = 32
_COM = 33  # 3 columns: p_BoBcm_B
_I_CM = 36  # 9 columns: the rotational inertia about Bcm, in B, row-major
_COLUMNS = 45
_FIXED, _REVOLUTE, _PRISMATIC = 0, 1, 2
_JOINT_KINDS = {"weld": _FIXED, "revolute": _REVOLUTE, "prismatic": _PRISMATIC}

# The actuation table, one row per propeller: its link, the wrench component it takes, p_BP
# (3), z_P in B (3), thrust_ratio, moment_ratio.
_F_LINK, _F_INPUT, _F_P, _F_Z, _F_THRUST, _F_MOMENT = 0, 1, 2, 5, 8, 9
_F_COLUMNS = 10

# The sensor table, one row per 3-axis reading (the measurement vector's order): its link, its
# kind, R_BS (9, row-major), p_BS (3) and a world vector (3: g_W of an accelerometer, m_W of a
# magnetometer).
_S_LINK, _S_KIND, _S_R, _S_P, _S_VEC = 0, 1, 2, 11, 14
_S_COLUMNS = 17
_ACCELEROMETER, _GYROSCOPE, _MAGNETOMETER = 0, 1, 2


def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover (inlined by numba)
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def _rotate(A, row, start, out):  # pragma: no cover (compiled)
    """out = A B (3 x 3), B the rotation held row-major in row[start : start + 9]."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * row[start + j] + A[i, 1] * row[start + 3 + j] + A[i, 2] * row[start + 6 + j]


def _link_poses(x, chain, R, p, ax, o, pf):  # pragma: no cover (compiled)
    """The poses of the chain's links at the positions leading x (q first), written into zeroed
    arrays: per link R_WB (R), p_WBo (p), the joint's axis in W (ax), the origin p_WMo of the
    joint's frame M (o) and that of its frame F (pf). Link k is the body B after its joint:
    X_WB = X_WP X_PF X_FM(q) X_MB, X_FM a rotation about the axis by q (revolute) or a
    translation along it by q (prismatic); a weld's row holds its whole X_PB as X_PF."""
    n = chain.shape[0]
    R_WF = np.empty((3, 3))
    R_FM = np.empty((3, 3))
    R_WM = np.empty((3, 3))
    for i in range(3):
        R[0, i, i] = 1.0
    for k in range(1, n):
        par, kind = int(chain[k, _PARENT]), int(chain[k, _KIND])
        _rotate(R[par], chain[k], _X_PF, R_WF)  # R_WF = R_WP R_PF
        for i in range(3):
            pf[k, i] = p[par, i] + (
                R[par, i, 0] * chain[k, _X_PF + 9]
                + R[par, i, 1] * chain[k, _X_PF + 10]
                + R[par, i, 2] * chain[k, _X_PF + 11]
            )
        if kind == _FIXED:
            for i in range(3):
                p[k, i] = pf[k, i]
                for j in range(3):
                    R[k, i, j] = R_WF[i, j]
            continue
        ux, uy, uz = chain[k, _AXIS], chain[k, _AXIS + 1], chain[k, _AXIS + 2]
        qk = x[int(chain[k, _Q])]
        for i in range(3):
            ax[k, i] = R_WF[i, 0] * ux + R_WF[i, 1] * uy + R_WF[i, 2] * uz
        if kind == _REVOLUTE:
            c, s = math.cos(qk), math.sin(qk)
            t = 1.0 - c
            R_FM[0, 0], R_FM[0, 1], R_FM[0, 2] = t * ux * ux + c, t * ux * uy - s * uz, t * ux * uz + s * uy
            R_FM[1, 0], R_FM[1, 1], R_FM[1, 2] = t * ux * uy + s * uz, t * uy * uy + c, t * uy * uz - s * ux
            R_FM[2, 0], R_FM[2, 1], R_FM[2, 2] = t * ux * uz - s * uy, t * uy * uz + s * ux, t * uz * uz + c
            for i in range(3):
                o[k, i] = pf[k, i]
                for j in range(3):
                    R_WM[i, j] = R_WF[i, 0] * R_FM[0, j] + R_WF[i, 1] * R_FM[1, j] + R_WF[i, 2] * R_FM[2, j]
        else:  # _PRISMATIC: M's origin moves along the axis by q
            for i in range(3):
                o[k, i] = pf[k, i] + ax[k, i] * qk
                for j in range(3):
                    R_WM[i, j] = R_WF[i, j]
        _rotate(R_WM, chain[k], _X_MB, R[k])  # R_WB = R_WM R_MB
        for i in range(3):
            p[k, i] = o[k, i] + (
                R_WM[i, 0] * chain[k, _X_MB + 9] + R_WM[i, 1] * chain[k, _X_MB + 10] + R_WM[i, 2] * chain[k, _X_MB + 11]
            )


def _body_jacobians(k, chain, p, ax, o, Jw, Jv):  # pragma: no cover (compiled)
    """J_w and J_vBo (3 x nv each, into zeroed arrays) of link k's body origin, from the poses
    of `_link_poses`: a revolute joint's column is a_W (in J_w) and a_W x (p_WBo - p_WMo) (in
    J_v), a prismatic joint's a_W (in J_v)."""
    j = k
    while j > 0:
        kind, col = int(chain[j, _KIND]), int(chain[j, _V])
        if kind == _REVOLUTE:
            r0, r1, r2 = p[k, 0] - o[j, 0], p[k, 1] - o[j, 1], p[k, 2] - o[j, 2]
            Jw[0, col], Jw[1, col], Jw[2, col] = ax[j, 0], ax[j, 1], ax[j, 2]
            Jv[0, col], Jv[1, col], Jv[2, col] = _cross(ax[j, 0], ax[j, 1], ax[j, 2], r0, r1, r2)
        elif kind == _PRISMATIC:
            Jv[0, col], Jv[1, col], Jv[2, col] = ax[j, 0], ax[j, 1], ax[j, 2]
        j = int(chain[j, _PARENT])


def _chain_terms(x, u, chain, g_W, forces, damping, R, w, al, ac, Jw, Jv, M, tau):  # pragma: no cover (compiled)
    """The chain's kinematics and dynamics terms at x = (q, v), written into zeroed arrays: per
    link R_WB (R), w_WB (w), and at vdot = 0 alpha_WB (al) and a_WBo (ac), the Jacobians J_w (Jw)
    and J_vBo (Jv) of the body origins (3 x nv each); the mass matrix M and the generalized forces
    tau of gravity, the velocity terms, `damping` times the joints' damping and the actuation u
    through `forces`, so that M vdot = tau."""
    n = chain.shape[0]
    nv = x.shape[0] // 2
    p = np.zeros((n, 3))  # p_WBo
    v = np.zeros((n, 3))  # v_WBo
    ax = np.zeros((n, 3))  # the joint's axis in W
    o = np.zeros((n, 3))  # p_WMo, the origin of the joint's frame M
    pf = np.zeros((n, 3))  # p_WFo, the origin of the joint's frame F
    _link_poses(x, chain, R, p, ax, o, pf)
    # The velocities and the accelerations at vdot = 0, from the world out.
    for k in range(1, n):
        par, kind = int(chain[k, _PARENT]), int(chain[k, _KIND])
        # The velocity and bias acceleration of F's origin (fixed in the parent).
        r0, r1, r2 = pf[k, 0] - p[par, 0], pf[k, 1] - p[par, 1], pf[k, 2] - p[par, 2]
        wx, wy, wz = w[par, 0], w[par, 1], w[par, 2]
        c0, c1, c2 = _cross(wx, wy, wz, r0, r1, r2)
        vf0, vf1, vf2 = v[par, 0] + c0, v[par, 1] + c1, v[par, 2] + c2
        d0, d1, d2 = _cross(al[par, 0], al[par, 1], al[par, 2], r0, r1, r2)
        e0, e1, e2 = _cross(wx, wy, wz, c0, c1, c2)
        af0, af1, af2 = ac[par, 0] + d0 + e0, ac[par, 1] + d1 + e1, ac[par, 2] + d2 + e2
        if kind == _FIXED:
            for i in range(3):
                w[k, i] = w[par, i]
                al[k, i] = al[par, i]
            v[k, 0], v[k, 1], v[k, 2] = vf0, vf1, vf2
            ac[k, 0], ac[k, 1], ac[k, 2] = af0, af1, af2
            continue
        qk = x[int(chain[k, _Q])]
        qd = x[nv + int(chain[k, _V])]
        a0, a1, a2 = ax[k, 0], ax[k, 1], ax[k, 2]
        if kind == _REVOLUTE:
            w[k, 0], w[k, 1], w[k, 2] = wx + a0 * qd, wy + a1 * qd, wz + a2 * qd
            g0, g1, g2 = _cross(wx, wy, wz, a0 * qd, a1 * qd, a2 * qd)
            al[k, 0], al[k, 1], al[k, 2] = al[par, 0] + g0, al[par, 1] + g1, al[par, 2] + g2
            vo0, vo1, vo2 = vf0, vf1, vf2
            ao0, ao1, ao2 = af0, af1, af2
        else:  # _PRISMATIC: M's origin moves along the axis by q
            for i in range(3):
                w[k, i] = w[par, i]
                al[k, i] = al[par, i]
            m0, m1, m2 = a0 * qk, a1 * qk, a2 * qk
            h0, h1, h2 = _cross(wx, wy, wz, m0, m1, m2)
            vo0, vo1, vo2 = vf0 + h0 + a0 * qd, vf1 + h1 + a1 * qd, vf2 + h2 + a2 * qd
            i0, i1, i2 = _cross(al[par, 0], al[par, 1], al[par, 2], m0, m1, m2)
            j0, j1, j2 = _cross(wx, wy, wz, h0, h1, h2)
            k0, k1, k2 = _cross(wx, wy, wz, a0 * qd, a1 * qd, a2 * qd)
            ao0, ao1, ao2 = af0 + i0 + j0 + 2.0 * k0, af1 + i1 + j1 + 2.0 * k1, af2 + i2 + j2 + 2.0 * k2
        # The body origin from M's: v = v_Mo + w x r, a = a_Mo + alpha x r + w x (w x r).
        r0, r1, r2 = p[k, 0] - o[k, 0], p[k, 1] - o[k, 1], p[k, 2] - o[k, 2]
        c0, c1, c2 = _cross(w[k, 0], w[k, 1], w[k, 2], r0, r1, r2)
        v[k, 0], v[k, 1], v[k, 2] = vo0 + c0, vo1 + c1, vo2 + c2
        d0, d1, d2 = _cross(al[k, 0], al[k, 1], al[k, 2], r0, r1, r2)
        e0, e1, e2 = _cross(w[k, 0], w[k, 1], w[k, 2], c0, c1, c2)
        ac[k, 0], ac[k, 1], ac[k, 2] = ao0 + d0 + e0, ao1 + d1 + e1, ao2 + d2 + e2
    # Jacobians of each body origin: J_w[k] and J_v[k] (3 x nv each).
    for k in range(1, n):
        _body_jacobians(k, chain, p, ax, o, Jw[k], Jv[k])
    # M and the generalized forces tau (gravity, velocity terms, damping, actuation).
    Jc = np.empty((3, nv))
    I_W = np.empty((3, 3))
    IR = np.empty((3, 3))
    for k in range(1, n):
        m = chain[k, _MASS]
        if m == 0.0:
            continue
        # r = R c (Bo to Bcm in W), J_vBcm = J_v + J_w x r, a_Bcm at vdot = 0.
        rc0 = R[k, 0, 0] * chain[k, _COM] + R[k, 0, 1] * chain[k, _COM + 1] + R[k, 0, 2] * chain[k, _COM + 2]
        rc1 = R[k, 1, 0] * chain[k, _COM] + R[k, 1, 1] * chain[k, _COM + 1] + R[k, 1, 2] * chain[k, _COM + 2]
        rc2 = R[k, 2, 0] * chain[k, _COM] + R[k, 2, 1] * chain[k, _COM + 1] + R[k, 2, 2] * chain[k, _COM + 2]
        for col in range(nv):
            c0, c1, c2 = _cross(Jw[k, 0, col], Jw[k, 1, col], Jw[k, 2, col], rc0, rc1, rc2)
            Jc[0, col], Jc[1, col], Jc[2, col] = Jv[k, 0, col] + c0, Jv[k, 1, col] + c1, Jv[k, 2, col] + c2
        wx, wy, wz = w[k, 0], w[k, 1], w[k, 2]
        c0, c1, c2 = _cross(wx, wy, wz, rc0, rc1, rc2)
        d0, d1, d2 = _cross(al[k, 0], al[k, 1], al[k, 2], rc0, rc1, rc2)
        e0, e1, e2 = _cross(wx, wy, wz, c0, c1, c2)
        # m (g - a_Bcm): the gravity and the translational bias, as one force at Bcm.
        f0 = m * (g_W[0] - (ac[k, 0] + d0 + e0))
        f1 = m * (g_W[1] - (ac[k, 1] + d1 + e1))
        f2 = m * (g_W[2] - (ac[k, 2] + d2 + e2))
        # I_W = R I_cm R^T; the bias moment I_W alpha + w x (I_W w), taken with a minus sign.
        for i in range(3):
            for j in range(3):
                IR[i, j] = (
                    chain[k, _I_CM + 3 * i] * R[k, j, 0]
                    + chain[k, _I_CM + 3 * i + 1] * R[k, j, 1]
                    + chain[k, _I_CM + 3 * i + 2] * R[k, j, 2]
                )
        for i in range(3):
            for j in range(3):
                I_W[i, j] = R[k, i, 0] * IR[0, j] + R[k, i, 1] * IR[1, j] + R[k, i, 2] * IR[2, j]
        Iw0 = I_W[0, 0] * wx + I_W[0, 1] * wy + I_W[0, 2] * wz
        Iw1 = I_W[1, 0] * wx + I_W[1, 1] * wy + I_W[1, 2] * wz
        Iw2 = I_W[2, 0] * wx + I_W[2, 1] * wy + I_W[2, 2] * wz
        h0, h1, h2 = _cross(wx, wy, wz, Iw0, Iw1, Iw2)
        t0 = -(I_W[0, 0] * al[k, 0] + I_W[0, 1] * al[k, 1] + I_W[0, 2] * al[k, 2] + h0)
        t1 = -(I_W[1, 0] * al[k, 0] + I_W[1, 1] * al[k, 1] + I_W[1, 2] * al[k, 2] + h1)
        t2 = -(I_W[2, 0] * al[k, 0] + I_W[2, 1] * al[k, 1] + I_W[2, 2] * al[k, 2] + h2)
        for a in range(nv):
            tau[a] += Jc[0, a] * f0 + Jc[1, a] * f1 + Jc[2, a] * f2
            tau[a] += Jw[k, 0, a] * t0 + Jw[k, 1, a] * t1 + Jw[k, 2, a] * t2
            IJ0 = I_W[0, 0] * Jw[k, 0, a] + I_W[0, 1] * Jw[k, 1, a] + I_W[0, 2] * Jw[k, 2, a]
            IJ1 = I_W[1, 0] * Jw[k, 0, a] + I_W[1, 1] * Jw[k, 1, a] + I_W[1, 2] * Jw[k, 2, a]
            IJ2 = I_W[2, 0] * Jw[k, 0, a] + I_W[2, 1] * Jw[k, 1, a] + I_W[2, 2] * Jw[k, 2, a]
            for b in range(a, nv):
                M[a, b] += m * (Jc[0, a] * Jc[0, b] + Jc[1, a] * Jc[1, b] + Jc[2, a] * Jc[2, b]) + (
                    Jw[k, 0, b] * IJ0 + Jw[k, 1, b] * IJ1 + Jw[k, 2, b] * IJ2
                )
    for a in range(nv):
        for b in range(a):
            M[a, b] = M[b, a]
    for k in range(1, n):
        if chain[k, _KIND] != _FIXED:
            col = int(chain[k, _V])
            tau[col] -= damping * chain[k, _DAMPING] * x[nv + col]
    _add_actuation(u, forces, R, Jw, Jv, tau)


def _add_actuation(u, forces, R, Jw, Jv, tau):  # pragma: no cover (compiled)
    """tau += the generalized forces of the actuation u through `forces` (Drake's `Propeller`:
    force thrust_ratio u_i along +z_P at P's origin, moment moment_ratio u_i about +z_P), at the
    link poses R and Jacobians Jw, Jv of `_chain_terms`."""
    nv = tau.shape[0]
    rp = np.empty(3)
    dz = np.empty(3)
    for r in range(forces.shape[0]):
        k, ui = int(forces[r, _F_LINK]), int(forces[r, _F_INPUT])
        for i in range(3):
            rp[i] = R[k, i, 0] * forces[r, _F_P] + R[k, i, 1] * forces[r, _F_P + 1] + R[k, i, 2] * forces[r, _F_P + 2]
            dz[i] = R[k, i, 0] * forces[r, _F_Z] + R[k, i, 1] * forces[r, _F_Z + 1] + R[k, i, 2] * forces[r, _F_Z + 2]
        F = forces[r, _F_THRUST] * u[ui]
        T = forces[r, _F_MOMENT] * u[ui]
        for a in range(nv):
            c0, c1, c2 = _cross(Jw[k, 0, a], Jw[k, 1, a], Jw[k, 2, a], rp[0], rp[1], rp[2])
            jp0, jp1, jp2 = Jv[k, 0, a] + c0, Jv[k, 1, a] + c1, Jv[k, 2, a] + c2
            tau[a] += F * (jp0 * dz[0] + jp1 * dz[1] + jp2 * dz[2])
            tau[a] += T * (Jw[k, 0, a] * dz[0] + Jw[k, 1, a] * dz[1] + Jw[k, 2, a] * dz[2])


def _cholesky(M, L):  # pragma: no cover (compiled)
    """L (zeroed, lower triangular) with M = L L^T (a non-positive pivot gives NaN)."""
    nv = M.shape[0]
    for i in range(nv):
        for j in range(i + 1):
            s = M[i, j]
            for q in range(j):
                s -= L[i, q] * L[j, q]
            if i == j:
                L[i, i] = math.sqrt(s) if s > 0.0 else math.nan
            else:
                L[i, j] = s / L[j, j]


def _solve_and_read(x, L, tau, R, w, al, ac, Jw, Jv, sensors, xdot, y):  # pragma: no cover (compiled)
    """xdot = (v, vdot) with L L^T vdot = tau, and the readings y of `sensors`, from the terms of
    `_chain_terms` at x."""
    nv = x.shape[0] // 2
    vdot = np.empty(nv)
    for i in range(nv):
        s = tau[i]
        for q in range(i):
            s -= L[i, q] * vdot[q]
        vdot[i] = s / L[i, i]
    for i in range(nv - 1, -1, -1):
        s = vdot[i]
        for q in range(i + 1, nv):
            s -= L[q, i] * vdot[q]
        vdot[i] = s / L[i, i]
    for i in range(nv):
        xdot[i] = x[nv + i]
        xdot[nv + i] = vdot[i]
    # The readings, in the sensor frames.
    R_WS = np.empty((3, 3))
    for r in range(sensors.shape[0]):
        k, kind = int(sensors[r, _S_LINK]), int(sensors[r, _S_KIND])
        _rotate(R[k], sensors[r], _S_R, R_WS)  # R_WS = R_WB R_BS
        if kind == _GYROSCOPE:
            m0, m1, m2 = w[k, 0], w[k, 1], w[k, 2]
        elif kind == _MAGNETOMETER:
            m0, m1, m2 = sensors[r, _S_VEC], sensors[r, _S_VEC + 1], sensors[r, _S_VEC + 2]
        else:
            # alpha = alpha_0 + J_w vdot, a_Bo = a_0 + J_v vdot, then the sensor's point.
            b0, b1, b2 = al[k, 0], al[k, 1], al[k, 2]
            l0, l1, l2 = ac[k, 0], ac[k, 1], ac[k, 2]
            for a in range(nv):
                b0 += Jw[k, 0, a] * vdot[a]
                b1 += Jw[k, 1, a] * vdot[a]
                b2 += Jw[k, 2, a] * vdot[a]
                l0 += Jv[k, 0, a] * vdot[a]
                l1 += Jv[k, 1, a] * vdot[a]
                l2 += Jv[k, 2, a] * vdot[a]
            rs0 = R[k, 0, 0] * sensors[r, _S_P] + R[k, 0, 1] * sensors[r, _S_P + 1] + R[k, 0, 2] * sensors[r, _S_P + 2]
            rs1 = R[k, 1, 0] * sensors[r, _S_P] + R[k, 1, 1] * sensors[r, _S_P + 1] + R[k, 1, 2] * sensors[r, _S_P + 2]
            rs2 = R[k, 2, 0] * sensors[r, _S_P] + R[k, 2, 1] * sensors[r, _S_P + 1] + R[k, 2, 2] * sensors[r, _S_P + 2]
            c0, c1, c2 = _cross(w[k, 0], w[k, 1], w[k, 2], rs0, rs1, rs2)
            d0, d1, d2 = _cross(b0, b1, b2, rs0, rs1, rs2)
            e0, e1, e2 = _cross(w[k, 0], w[k, 1], w[k, 2], c0, c1, c2)
            m0 = l0 + d0 + e0 - sensors[r, _S_VEC]
            m1 = l1 + d1 + e1 - sensors[r, _S_VEC + 1]
            m2 = l2 + d2 + e2 - sensors[r, _S_VEC + 2]
        for j in range(3):
            y[3 * r + j] = R_WS[0, j] * m0 + R_WS[1, j] * m1 + R_WS[2, j] * m2


# The plain helpers the kernels call, compiled with each kernel (compiled.compiled); `_add_actuation`,
# `_cholesky` and `_solve_and_read` are compiled once as kernels of their own and linked into those
# that call them (see the getters below).
_HELPERS = (_cross, _rotate, _link_poses, _body_jacobians)


def _model_kernel(x, u, chain, g_W, forces, sensors, xdot, y):  # pragma: no cover (compiled)
    """xdot = f(x, u) and y = h(x, u) (its rows: one per row of `sensors`, none for f alone),
    written into xdot (2 nv) and y (3 per sensor row), for the tables above and gravity g_W.
    Plain loops: the same function runs compiled (numba) and in Python, to the same floats."""
    n = chain.shape[0]
    nv = x.shape[0] // 2
    R = np.zeros((n, 3, 3))
    w = np.zeros((n, 3))
    al = np.zeros((n, 3))
    ac = np.zeros((n, 3))
    Jw = np.zeros((n, 3, nv))
    Jv = np.zeros((n, 3, nv))
    M = np.zeros((nv, nv))
    tau = np.zeros(nv)
    _chain_terms(x, u, chain, g_W, forces, 1.0, R, w, al, ac, Jw, Jv, M, tau)
    # vdot = M^-1 tau by Cholesky (M = L L^T).
    L = np.zeros((nv, nv))
    _cholesky(M, L)
    _solve_and_read(x, L, tau, R, w, al, ac, Jw, Jv, sensors, xdot, y)


def _predict_kernel(x, u, chain, g_W, forces, sensors, T, predict, x_bar, y):  # pragma: no cover (compiled)
    """The estimator's prediction and its reading in one call: x_bar = x + T/2 (f(x) + f(x + T
    f(x))) (Heun's step under u; x itself when not `predict`) and y = h(x_bar, u), written into
    x_bar and y. The same operations in the same order as those steps done one `_model_kernel`
    call and one numpy expression at a time: the same floats (tested)."""
    nx = x.shape[0]
    no_sensors = np.zeros((0, sensors.shape[1]))
    no_readings = np.zeros(0)
    if predict:
        k1 = np.empty(nx)
        _model_kernel(x, u, chain, g_W, forces, no_sensors, k1, no_readings)
        xs = np.empty(nx)
        for i in range(nx):
            xs[i] = x[i] + T * k1[i]
        k2 = np.empty(nx)
        _model_kernel(xs, u, chain, g_W, forces, no_sensors, k2, no_readings)
        half = 0.5 * T
        for i in range(nx):
            x_bar[i] = x[i] + half * (k1[i] + k2[i])
    else:
        for i in range(nx):
            x_bar[i] = x[i]
    _model_kernel(x_bar, u, chain, g_W, forces, sensors, np.empty(nx), y)


def mass_bias_kernel(x, chain, g_W, M, h):  # pragma: no cover (compiled)
    """The mass matrix M (nv x nv) and h = C(q, v) v - tau_g(q) at x, the terms of M vdot + h =
    tau_applied (no damping, no actuation: what Drake's inverse dynamics at vdot = 0 with the
    gravity field gives), written into M and h."""
    n = chain.shape[0]
    nv = x.shape[0] // 2
    for a in range(nv):
        h[a] = 0.0
        for b in range(nv):
            M[a, b] = 0.0
    tau = np.zeros(nv)
    _chain_terms(
        x,
        np.zeros(0),
        chain,
        g_W,
        np.zeros((0, _F_COLUMNS)),
        0.0,
        np.zeros((n, 3, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3, nv)),
        np.zeros((n, 3, nv)),
        M,
        tau,
    )
    for a in range(nv):
        h[a] = -tau[a]


def _basis_kernel(x, chain, g_W, forces, sensors, T, delta, scale, basis):  # pragma: no cover (compiled)
    """The estimator's Jacobian basis at x (see StateEstimator._jacobian_basis): row 0
    [I + T A_0 | H_0], row i [T A_i | H_i] (A = d xdot / dx, H = dy/dx; A_0, H_0 at u = 0 and
    A_i, H_i the parts of the unit wrench e_i, f and h being affine in u), each matrix row-major.
    Five-point central differences of f and h with the step delta (1 + |x_j|) in x_j (truncation
    error ~ step^4); the unit wrenches' parts from the wrenches scale e_i, divided by scale (their
    difference to u = 0 then stands well above the rounding of f and h). At each displaced state
    the chain's terms and the Cholesky factor of M, which do not depend on u, are computed once
    for the 1 + nu wrenches (the same floats as `_model_kernel` at each wrench)."""
    n = chain.shape[0]
    nx = x.shape[0]
    nv = nx // 2
    nu = basis.shape[0] - 1
    ny = 3 * sensors.shape[0]
    m = nx * nx
    xs = x.copy()
    f = np.empty((nu + 1, 4, nx))
    y = np.empty((nu + 1, 4, ny))
    us = np.zeros((nu + 1, nu))  # 0, then scale e_i
    for i in range(nu):
        us[1 + i, i] = scale
    no_u = np.zeros(0)
    no_forces = np.zeros((0, forces.shape[1]))
    R = np.empty((n, 3, 3))
    w = np.empty((n, 3))
    al = np.empty((n, 3))
    ac = np.empty((n, 3))
    Jw = np.empty((n, 3, nv))
    Jv = np.empty((n, 3, nv))
    M = np.empty((nv, nv))
    L = np.empty((nv, nv))
    common = np.empty(nv)  # tau without the actuation
    tau = np.empty(nv)
    offsets = (2.0, 1.0, -1.0, -2.0)  # x + 2d, x + d, x - d, x - 2d
    weights = (-1.0, 8.0, -8.0, 1.0)  # their weights, over 12 d
    for j in range(nx):
        d = delta * (1.0 + abs(x[j]))
        for s in range(4):
            xs[j] = x[j] + offsets[s] * d
            # zeroed, as `_model_kernel` allocates them
            R.fill(0.0)
            w.fill(0.0)
            al.fill(0.0)
            ac.fill(0.0)
            Jw.fill(0.0)
            Jv.fill(0.0)
            M.fill(0.0)
            L.fill(0.0)
            common.fill(0.0)
            _chain_terms(xs, no_u, chain, g_W, no_forces, 1.0, R, w, al, ac, Jw, Jv, M, common)
            _cholesky(M, L)
            for i in range(nu + 1):
                for a in range(nv):
                    tau[a] = common[a]
                _add_actuation(us[i], forces, R, Jw, Jv, tau)
                _solve_and_read(xs, L, tau, R, w, al, ac, Jw, Jv, sensors, f[i, s], y[i, s])
        xs[j] = x[j]
        inv = 1.0 / (12.0 * d)
        for i in range(nu + 1):
            for r in range(nx):
                acc = 0.0
                for s in range(4):
                    acc += weights[s] * f[i, s, r]
                basis[i, r * nx + j] = acc * inv
            for r in range(ny):
                acc = 0.0
                for s in range(4):
                    acc += weights[s] * y[i, s, r]
                basis[i, m + r * nx + j] = acc * inv
    for i in range(1, nu + 1):  # the unit wrenches' parts
        for c in range(m + ny * nx):
            basis[i, c] = (basis[i, c] - basis[0, c]) / scale
    for i in range(nu + 1):
        for c in range(m):
            basis[i, c] *= T
    for r in range(nx):
        basis[0, r * nx + r] += 1.0


def drag_kernel(u, chain, drag, kinematics, tau):  # pragma: no cover (compiled)
    """The aerodynamic drag (drake_pfl/systems/wind.py) as generalized forces: tau = sum_B
    J_vBo^T F_B, F_B = c_B |w - v_WBo| (w - v_WBo), v_WBo = J_vBo v, for u = (q, v, w_W), the
    chain table `chain` and the drag table `drag` (one row per body, in its order: the body's
    link and c_B = 1/2 rho CdA). Writes tau (nv) and, per drag body (its row of `kinematics`,
    3 + 3 nv), p_WBo and then J_vBo row-major. Plain loops: the same function runs compiled
    (numba) and in Python, to the same floats."""
    n = chain.shape[0]
    nv = tau.shape[0]
    nq = u.shape[0] - 3 - nv
    R = np.zeros((n, 3, 3))
    p = np.zeros((n, 3))
    ax = np.zeros((n, 3))
    o = np.zeros((n, 3))
    pf = np.zeros((n, 3))
    _link_poses(u, chain, R, p, ax, o, pf)
    Jw = np.empty((3, nv))
    Jv = np.empty((3, nv))
    for j in range(nv):
        tau[j] = 0.0
    for slot in range(drag.shape[0]):
        k = int(drag[slot, 0])
        for i in range(3):
            for j in range(nv):
                Jw[i, j] = 0.0
                Jv[i, j] = 0.0
        _body_jacobians(k, chain, p, ax, o, Jw, Jv)
        J = kinematics[slot]  # p_WBo, then J_vBo row-major
        for i in range(3):
            J[i] = p[k, i]
            for j in range(nv):
                J[3 + i * nv + j] = Jv[i, j]
        # The air's velocity relative to Bo, w - J v, and the drag F = c |w - v| (w - v).
        e0, e1, e2 = u[nq + nv], u[nq + nv + 1], u[nq + nv + 2]
        for j in range(nv):
            vj = u[nq + j]
            e0 -= Jv[0, j] * vj
            e1 -= Jv[1, j] * vj
            e2 -= Jv[2, j] * vj
        f = drag[slot, 1] * math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        F0, F1, F2 = f * e0, f * e1, f * e2
        for j in range(nv):
            tau[j] += Jv[0, j] * F0 + Jv[1, j] * F1 + Jv[2, j] * F2


def _row_of(X) -> np.ndarray:
    """[R row-major, p] (12) of a RigidTransform."""
    return np.concatenate((X.rotation().matrix().ravel(), X.translation()))


def chain_table(plant, *, dynamics: bool = True) -> tuple[np.ndarray, dict] | None:
    """The chain table of every body of the finalized `plant` (see _PARENT ..) and each body
    index's row, or None when a joint is not a weld, a revolute or a prismatic joint or when q and
    v differ in size; with `dynamics` (the model's f, M and h) also when the plant has a force
    element besides gravity, gravity off for a model instance or a joint actuator with reflected
    rotor inertia (none written here). Without it the table serves the kinematics only (the drag)."""
    if plant.num_positions() != plant.num_velocities():
        return None
    if dynamics:
        if plant.num_force_elements() != 1:
            return None
        for index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(index)
            if actuator.default_rotor_inertia() * actuator.default_gear_ratio() ** 2 != 0.0:
                return None
        gravity = plant.gravity_field()
        if not all(gravity.is_enabled(ModelInstanceIndex(i)) for i in range(plant.num_model_instances())):
            return None
    inboard = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.type_name() not in _JOINT_KINDS:
            return None
        inboard[joint.child_body().index()] = joint
    world = np.zeros(_COLUMNS)
    world[_X_PF : _X_PF + 12] = world[_X_MB : _X_MB + 12] = _row_of(
        plant.world_body().body_frame().GetFixedPoseInBodyFrame()
    )
    world[_PARENT] = -1.0
    rows, row_of = [world], {plant.world_body().index(): 0}

    def add(body_index):
        if body_index in row_of:
            return row_of[body_index]
        joint = inboard.get(body_index)
        if joint is None:
            return None
        parent = add(joint.parent_body().index())
        if parent is None:
            return None
        row = np.zeros(_COLUMNS)
        row[[_PARENT, _KIND]] = parent, _JOINT_KINDS[joint.type_name()]
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_MB = joint.frame_on_child().GetFixedPoseInBodyFrame().inverse()
        if row[_KIND] == _FIXED:
            row[_X_PF : _X_PF + 12] = _row_of(X_PF.multiply(joint.X_FM()).multiply(X_MB))
            row[_X_MB : _X_MB + 9] = np.eye(3).ravel()  # X_MB: the identity
        else:
            row[[_Q, _V]] = joint.position_start(), joint.velocity_start()
            row[_X_PF : _X_PF + 12], row[_X_MB : _X_MB + 12] = _row_of(X_PF), _row_of(X_MB)
            axis = joint.revolute_axis() if row[_KIND] == _REVOLUTE else joint.translation_axis()
            row[_AXIS : _AXIS + 3] = axis
            row[_DAMPING] = joint.default_damping()
        body = plant.get_body(body_index)
        M_BBo_B = body.default_spatial_inertia()
        p_BoBcm_B = M_BBo_B.get_com()
        row[_MASS] = M_BBo_B.get_mass()
        row[_COM : _COM + 3] = p_BoBcm_B
        row[_I_CM : _I_CM + 9] = M_BBo_B.Shift(p_BoBcm_B).CalcRotationalInertia().CopyToFullMatrix3().ravel()
        rows.append(row)
        row_of[body_index] = len(rows) - 1
        return row_of[body_index]

    for index in range(plant.num_bodies()):
        if add(BodyIndex(index)) is None:
            return None
    return np.array(rows), row_of


def actuation_table(propellers, row_of: dict) -> np.ndarray:
    """The actuation table (see _F_LINK ..) of Drake `PropellerInfo`s, the i-th taking the
    command u_i."""
    rows = np.zeros((len(propellers), _F_COLUMNS))
    for i, info in enumerate(propellers):
        rows[i, [_F_LINK, _F_INPUT, _F_THRUST, _F_MOMENT]] = (
            row_of[info.body_index],
            i,
            info.thrust_ratio,
            info.moment_ratio,
        )
        rows[i, _F_P : _F_P + 3] = info.X_BP.translation()
        rows[i, _F_Z : _F_Z + 3] = info.X_BP.rotation().col(2)
    return rows


def sensor_table(plant, config: SensorsConfig, row_of: dict) -> np.ndarray:
    """The sensor table (see _S_LINK ..) of the measurement vector's channels."""
    kinds = {"accelerometer": _ACCELEROMETER, "gyroscope": _GYROSCOPE, "magnetometer": _MAGNETOMETER}
    imus = config.effective_imus()
    g_W = plant.gravity_field().gravity_vector()
    channels = measurement_channels(config)
    rows = np.zeros((len(channels), _S_COLUMNS))
    for r, ch in enumerate(channels):
        body = plant.GetBodyByName(BODY_OF_IMU[ch.imu])
        X_BS = imus[ch.imu].X_BS()
        rows[r, [_S_LINK, _S_KIND]] = row_of[body.index()], kinds[ch.kind]
        rows[r, _S_R : _S_R + 9] = X_BS.rotation().matrix().ravel()
        rows[r, _S_P : _S_P + 3] = X_BS.translation()
        if ch.kind == "accelerometer":
            rows[r, _S_VEC : _S_VEC + 3] = g_W
        elif ch.kind == "magnetometer":
            rows[r, _S_VEC : _S_VEC + 3] = config.magnetic_field_W
    return rows


# "actuation", "cholesky", "solve", "terms", "model", "predict", "mass_bias", "basis", "drag": the
# compiled kernels, or None without numba
_COMPILED = {}
# The Jacobian basis' finite differences: the step, relative to 1 + |x_j|, about the fifth root of
# the machine epsilon, which balances the five-point stencil's truncation (step^4) against
# rounding (eps / step); and the size of the wrenches whose parts are taken (see _basis_kernel).
JACOBIAN_STEP = 7e-4
JACOBIAN_WRENCH = 1e3


def _warm_up_model():
    """A world and one revolute link with a mass, a propeller and an accelerometer."""
    chain = np.zeros((2, _COLUMNS))
    chain[:, _X_PF : _X_PF + 9] = chain[:, _X_MB : _X_MB + 9] = np.eye(3).ravel()
    chain[0, _PARENT] = -1.0
    chain[1, [_KIND, _AXIS, _MASS, _COM + 2, _I_CM]] = _REVOLUTE, 1.0, 1.0, -1.0, 1.0
    forces = np.zeros((1, _F_COLUMNS))
    forces[0, [_F_LINK, _F_Z, _F_THRUST]] = 1.0, 1.0, 1.0
    sensors = np.zeros((1, _S_COLUMNS))
    sensors[0, [_S_LINK, _S_R, _S_R + 4, _S_R + 8]] = 1.0
    return np.zeros(2), np.zeros(1), chain, np.array([0.0, 0.0, -9.81]), forces, sensors, np.zeros(2), np.zeros(3)


def _warm_up_terms():
    x, u, chain, g_W, forces, _, _, _ = _warm_up_model()
    n, nv = chain.shape[0], 1
    links = [np.zeros((n, 3, 3))] + [np.zeros((n, 3)) for _ in range(3)] + [np.zeros((n, 3, nv)) for _ in range(2)]
    return (x, u, chain, g_W, forces, 1.0, *links, np.zeros((nv, nv)), np.zeros(nv))


def _warm_up_parts():
    """Arguments of `_add_actuation`, `_cholesky` and `_solve_and_read` of the warm-up model's
    types."""
    x, u, chain, _, forces, sensors, xdot, y = _warm_up_model()
    n, nv = chain.shape[0], 1
    R, Jw, Jv = np.zeros((n, 3, 3)), np.zeros((n, 3, nv)), np.zeros((n, 3, nv))
    w, al, ac = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    M, L, tau = np.eye(nv), np.zeros((nv, nv)), np.zeros(nv)
    return (
        (u, forces, R, Jw, Jv, tau),
        (M, L),
        (x, np.eye(nv), tau, R, w, al, ac, Jw, Jv, sensors, xdot, y),
    )


def _compile(key, function, warm_up, *, what, fallback, helpers=(), linked=None):
    """`compiled.compiled` into this module's cache; `linked`: {name: the getter of a compiled
    kernel of this module that `function` calls under that name}. None when numba is off or not
    installed, or when a linked kernel is None."""
    kernels = {}
    for name, getter in (linked or {}).items():
        kernels[name] = getter()
        if kernels[name] is None:
            return None
    return compiled.compiled(
        _COMPILED, key, function, warm_up, what=what, fallback=fallback, helpers=helpers, linked=kernels
    )


def _compiled_part(key, function, index, what, helpers=()):
    """One of the parts `_chain_terms`, `_model_kernel` and `_basis_kernel` link, compiled by
    numba (cached on disk) on the `index`-th arguments of `_warm_up_parts`, or None."""
    return _compile(
        key,
        function,
        lambda: _warm_up_parts()[index],
        what=f"the compiled chain model's {what}",
        fallback="Drake's plant",
        helpers=helpers,
    )


def compiled_actuation():
    """`_add_actuation` compiled, for the kernels below, or None."""
    return _compiled_part("actuation", _add_actuation, 0, "actuation", helpers=(_cross,))


def compiled_cholesky():
    """`_cholesky` compiled, for the kernels below, or None."""
    return _compiled_part("cholesky", _cholesky, 1, "Cholesky factor")


def compiled_solve():
    """`_solve_and_read` compiled, for the kernels below, or None."""
    return _compiled_part("solve", _solve_and_read, 2, "solve and readings", helpers=(_cross, _rotate))


def compiled_chain_terms():
    """`_chain_terms` compiled by numba (cached on disk), which the compiled kernels below call,
    or None when numba is not installed or DRAKE_PFL_NO_NUMBA is set."""
    return _compile(
        "terms",
        _chain_terms,
        _warm_up_terms,
        what="the compiled chain model",
        fallback="Drake's plant",
        helpers=_HELPERS,
        linked={"_add_actuation": compiled_actuation},
    )


def compiled_model_kernel():
    """`_model_kernel` compiled by numba (cached on disk), or None when numba is not installed or
    DRAKE_PFL_NO_NUMBA is set (then the estimator stays on its model diagram)."""
    return _compile(
        "model",
        _model_kernel,
        _warm_up_model,
        what="StateEstimator: the compiled chain model",
        fallback="the model diagram",
        linked={
            "_chain_terms": compiled_chain_terms,
            "_cholesky": compiled_cholesky,
            "_solve_and_read": compiled_solve,
        },
    )


def warm_up_mass_bias():
    x, _, chain, g_W, _, _, _, _ = _warm_up_model()
    M = np.zeros((1, 1))
    return x, chain, g_W, M, np.zeros(1)


def compiled_mass_bias_kernel():
    """`mass_bias_kernel` compiled by numba (cached on disk), or None (then the controller stays
    on the plant's CalcMassMatrix and inverse dynamics)."""
    return _compile(
        "mass_bias",
        mass_bias_kernel,
        warm_up_mass_bias,
        what="PflController: the compiled chain model",
        fallback="the plant's CalcMassMatrix and inverse dynamics",
        linked={"_chain_terms": compiled_chain_terms},
    )


def _warm_up_predict():
    x, u, chain, g_W, forces, sensors, _, y = _warm_up_model()
    return x, u, chain, g_W, forces, sensors, 1e-3, True, np.zeros_like(x), y


def compiled_predict_kernel():
    """`_predict_kernel` compiled by numba (cached on disk), calling the compiled `_model_kernel`,
    or None (then the estimator predicts with `f` and `h`)."""
    return _compile(
        "predict",
        _predict_kernel,
        _warm_up_predict,
        what="StateEstimator: the compiled prediction",
        fallback="f and h",
        linked={"_model_kernel": compiled_model_kernel},
    )


def _warm_up_basis():
    x, u, chain, g_W, forces, sensors, _, _ = _warm_up_model()
    return x, chain, g_W, forces, sensors, 1e-3, JACOBIAN_STEP, JACOBIAN_WRENCH, np.zeros((2, 4 + 3 * 2))


def compiled_basis_kernel():
    """`_basis_kernel` compiled by numba (cached on disk), calling the compiled `_chain_terms`,
    `_cholesky`, `_solve_and_read` and `_add_actuation`, or None (then the Jacobians stay on the
    AutoDiffXd model diagram)."""
    return _compile(
        "basis",
        _basis_kernel,
        _warm_up_basis,
        what="StateEstimator: the compiled Jacobian basis",
        fallback="the AutoDiffXd model diagram",
        linked={
            "_chain_terms": compiled_chain_terms,
            "_cholesky": compiled_cholesky,
            "_solve_and_read": compiled_solve,
            "_add_actuation": compiled_actuation,
        },
    )


def _warm_up_drag():
    """A world and one revolute link that feels drag, of the drag kernel's argument types."""
    _, _, chain, _, _, _, _, _ = _warm_up_model()
    return np.zeros(5), chain, np.array([[1.0, 1.0]]), np.zeros((1, 6)), np.zeros(1)


def loaded_drag_kernel():
    """The compiled drag kernel if this process has it already (an earlier drag took it up),
    else None; it compiles or loads nothing."""
    return _COMPILED.get("drag")


def compiled_drag_kernel():
    """`drag_kernel` compiled by numba (cached on disk), or None when numba is not installed or
    DRAKE_PFL_NO_NUMBA is set (then the drag stays on the plant's Jacobians)."""
    return _compile(
        "drag",
        drag_kernel,
        _warm_up_drag,
        what="AerodynamicDrag: the compiled kernel",
        fallback="the plant's Jacobians",
        helpers=_HELPERS,
    )


class ChainModel:
    """f(x, u) and h(x, u) of a plant's chain, its actuation and its sensors (module docstring).
    `f` and `h` run `_model_kernel` compiled once `use_compiled_kernel` took it up, in Python
    before (slow: for checks)."""

    def __init__(self, chain: np.ndarray, g_W, forces: np.ndarray, sensors: np.ndarray):
        self.chain, self.forces, self.sensors = chain, forces, sensors
        self.g_W = np.asarray(g_W, float)
        self._no_sensors = np.zeros((0, _S_COLUMNS))
        self._no_readings = np.zeros(0)
        self._nx = 2 * int(max(chain[1:, _V].max() + 1, 0)) if len(chain) > 1 else 0
        self._kernel = _model_kernel
        self._predict_kernel = _predict_kernel
        self._basis_kernel = _basis_kernel
        self._mass_bias_kernel = mass_bias_kernel

    @classmethod
    def from_plant(cls, plant, propellers=(), sensors: SensorsConfig | None = None) -> "ChainModel | None":
        """The chain model of the finalized `plant` driven by `propellers` (Drake PropellerInfos,
        the i-th taking u_i) and read by the IMUs of `sensors` (none: no readings); None when the
        plant is not a chain this module writes (see `chain_table`)."""
        table = chain_table(plant)
        if table is None:
            return None
        chain, row_of = table
        model = cls(
            chain,
            plant.gravity_field().gravity_vector(),
            actuation_table(propellers, row_of),
            np.zeros((0, _S_COLUMNS)) if sensors is None else sensor_table(plant, sensors, row_of),
        )
        model._nx = plant.num_multibody_states()
        return model

    def use_compiled_kernel(self) -> bool:
        """Takes up the compiled kernels (numba); True if they are in use."""
        kernels = (
            compiled_model_kernel(),
            compiled_predict_kernel(),
            compiled_basis_kernel(),
            compiled_mass_bias_kernel(),
        )
        if all(k is not None for k in kernels):
            self._kernel, self._predict_kernel, self._basis_kernel, self._mass_bias_kernel = kernels
        return self.evaluates_compiled()

    def evaluates_compiled(self) -> bool:
        return self._kernel is not _model_kernel

    def f(self, x, u) -> np.ndarray:
        xdot = np.empty(self._nx)
        self._kernel(x, u, self.chain, self.g_W, self.forces, self._no_sensors, xdot, self._no_readings)
        return xdot

    def h(self, x, u) -> np.ndarray:
        xdot, y = np.empty(self._nx), np.empty(3 * self.sensors.shape[0])
        self._kernel(x, u, self.chain, self.g_W, self.forces, self.sensors, xdot, y)
        return y

    def predict(self, x, u, T: float, predict: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(x_bar, h(x_bar, u)): Heun's step x + T/2 (f(x, u) + f(x + T f(x, u), u)) over the
        sample period T (x itself when not `predict`) and its reading, in one call (see
        `_predict_kernel`); the same floats as those steps taken with `f` and `h`."""
        x_bar, y = np.empty(self._nx), np.empty(3 * self.sensors.shape[0])
        self._predict_kernel(x, u, self.chain, self.g_W, self.forces, self.sensors, T, predict, x_bar, y)
        return x_bar, y

    def jacobian_basis(self, x, num_inputs: int, T: float) -> np.ndarray:
        """The estimator's Jacobian basis at x for `num_inputs` wrench components and the sample
        period T (see `_basis_kernel`): (1 + nu, nx^2 + ny nx)."""
        basis = np.empty((1 + num_inputs, self._nx * self._nx + 3 * self.sensors.shape[0] * self._nx))
        self._basis_kernel(x, self.chain, self.g_W, self.forces, self.sensors, T, JACOBIAN_STEP, JACOBIAN_WRENCH, basis)
        return basis

    def mass_and_bias(self, x, g_W=None, out=None) -> tuple[np.ndarray, np.ndarray]:
        """M(q) (nv x nv, column-major like Drake's CalcMassMatrix: it is symmetric) and
        h = C(q, v) v - tau_g(q) at x (see `mass_bias_kernel`). `g_W`: the uniform field in
        place of the plant's gravity (3,), e.g. g - a_W for a chain whose base translates with
        acceleration a_W (docs/crane.md); None: the plant's gravity. `out`: (M, h) buffers to
        write into (M C-ordered, nv x nv; h (nv,)) instead of new arrays, for a caller that
        evaluates this at every sample."""
        nv = self._nx // 2
        M, h = (np.empty((nv, nv)), np.empty(nv)) if out is None else out
        self._mass_bias_kernel(x, self.chain, self.g_W if g_W is None else g_W, M, h)
        return M.T, h
