"""Finger: pseudo-rigid-body kinematics, statics and Lagrangian dynamics (thesis ch. 2, 4.1).

Coordinates (docs/model.md §2.2): relative joint angles theta = (theta1, theta2, theta3) and absolute
link angles q_i = theta1 + ... + theta_i (eq. 4.3). Base frame: origin at the proximal
end of link 0, x along the straight finger, y towards the palm; joint 1 sits at
(L0 + L_f1/2, 0). Gravity acts along -y.

The dynamics M(q) q'' + c(q, q') + g(q) + B q' + K_abs q = Q (eq. 4.36) are derived here
from the Lagrangian of section 4.1.1 — not copied from the printed eq. 4.24–4.30, which
are not self-consistent (docs/model.md §2.6):

* COM of link i at p_i = sum_{j<i} l_j e(q_j) + (l_i/2) e(q_i), e(q) = (cos q, sin q),
  so p_i = sum_j a_ij e(q_j) with a_ij = l_j (j < i), l_i/2 (j = i), 0 (j > i).
* T = 1/2 sum_jk mu_jk cos(q_j - q_k) q'_j q'_k + 1/2 sum_j J_j q'_j^2,
  mu_jk = sum_i m_i a_ij a_ik, J_j the COM inertia.
* M_jk = mu_jk cos(q_j - q_k) + J_j delta_jk;  c_j = sum_k mu_jk sin(q_j - q_k) q'_k^2;
  g_j = g cos(q_j) sum_i m_i a_ij;  K_abs of eq. 4.28;  B = alpha M(0) + beta K_abs
  (section 4.1.3: damping defined at q = 0 and held constant).

Everything broadcasts over leading batch axes: theta, q, qd have shape (..., 3).
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple

import numpy as np

from ._jit import njit, njit_inline
from .layout import Flat

# theta = A q, q = Linv theta
A_THETA_FROM_Q = np.array([[1.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]])
Q_FROM_THETA = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]])


V3 = Annotated[np.ndarray, (3,)]
M33 = Annotated[np.ndarray, (3, 3)]


class FingerModel(NamedTuple):
    """Arrays derived once from :class:`~sma_grip_env.params.finger.FingerParams` for the hot path.

    The one field list of the finger's parameter block (:mod:`~sma_grip_env.physics.layout`:
    the kernel's packing, unpacking and offsets come from it; :data:`FLAT` is the block alone)."""

    # the finger.* key's name where the value is that parameter (docs/model.md §5.7), else the
    # FingerParams property's; the equations' symbol in each comment
    l_m: V3                              # l_i: PRBM link lengths (3,), m
    joint1_x_m: float                    # x of joint 1, m
    K_Nm_per_rad: V3                     # K_i: joint stiffnesses (3,), N m/rad
    r_m: V3                              # r_i: tendon moment arms (3,), m
    mu_kgm2: M33                         # mu = a^T diag(m) a: mass coupling coefficients (3, 3), kg m^2
    J_com_kgm2: V3                       # J_i: COM inertias (3,), kg m^2
    grav_Nm: V3                          # g sum_i m_i a_ij (3,), N m (0 with gravity off)
    K_abs_Nm_per_rad: M33                # K_abs = A^T diag(K) A (3, 3), N m/rad (eq. 4.28)
    B_Nms_per_rad: M33                   # B = alpha M(0) + beta K_abs: Rayleigh damping (3, 3), N m s/rad
    K_relax_Nm_per_rad: V3               # K_r,i = relax_stiffness_ratio K_i: Maxwell-branch stiffnesses (3,), N m/rad
    relax_time_s: float                  # tau: relaxation time of the Maxwell dashpot, s
    relax_flow_angle_rad: float          # phi: Eyring flow angle of the Maxwell dashpot, rad (0 = linear dashpot)
    contact_angle_rad: V3                # theta_c,i = L_f,i / (H - t_i): contact angles (3,), rad (section 2.3 step 4)
    contact_stiffness_Nm_per_rad: float  # k_c: contact stiffness, N m/rad (0 = no contact)
    contact_smoothing_rad: float         # w_c: smoothing width of the contact onset, rad
    beta_rayleigh_s: float               # beta: Rayleigh beta, s (in B, and damping the contact: beta k_c')


@njit
def _t3(a, o):
    return (a[o], a[o + 1], a[o + 2])


FLAT = Flat(FingerModel)
"""The finger block alone as a float vector (``FLAT.pack(fm)``, ``FLAT.unpack(P)``); the
compiled kernels read it in its tuple form (:meth:`~sma_grip_env.physics.layout.Flat.compiled_unpack`)."""


@njit
def _t33_2d(a):
    return ((a[0, 0], a[0, 1], a[0, 2]), (a[1, 0], a[1, 1], a[1, 2]), (a[2, 0], a[2, 1], a[2, 2]))


@njit
def scalar_model(fm):
    """The tuple form of an array FingerModel (3x3 matrices as row tuples). The compiled
    equations index the model as ``fm.r_m[i]`` and ``fm.mu_kgm2[j][k]``, so they run on this form
    and on the array form alike; the tuple form holds no arrays, so passing it through
    compiled calls costs no reference counting (the hot path uses it; compiled kernels that
    receive the array form convert once at entry)."""
    return FingerModel(_t3(fm.l_m, 0), fm.joint1_x_m, _t3(fm.K_Nm_per_rad, 0), _t3(fm.r_m, 0), _t33_2d(fm.mu_kgm2),
                       _t3(fm.J_com_kgm2, 0), _t3(fm.grav_Nm, 0), _t33_2d(fm.K_abs_Nm_per_rad),
                       _t33_2d(fm.B_Nms_per_rad), _t3(fm.K_relax_Nm_per_rad, 0), fm.relax_time_s,
                       fm.relax_flow_angle_rad, _t3(fm.contact_angle_rad, 0), fm.contact_stiffness_Nm_per_rad,
                       fm.contact_smoothing_rad, fm.beta_rayleigh_s)


def build_finger_model(fp, gravity: bool = True) -> FingerModel:
    """Collect the derived arrays of a FingerParams (pure; cache the result)."""
    l = fp.l_m
    m = fp.m_kg
    a = np.array([[l[0] / 2, 0.0, 0.0], [l[0], l[1] / 2, 0.0], [l[0], l[1], l[2] / 2]])
    mu = a.T @ np.diag(m) @ a
    K = fp.K_Nm_per_rad
    K_abs = A_THETA_FROM_Q.T @ np.diag(K) @ A_THETA_FROM_Q
    J = fp.J_com_kgm2
    M0 = mu + np.diag(J)
    B = fp.alpha_rayleigh_per_s * M0 + fp.beta_rayleigh_s * K_abs
    g = fp.g_m_s2 if gravity else 0.0
    return FingerModel(l_m=l, joint1_x_m=fp.joint1_x_m, K_Nm_per_rad=K, r_m=fp.r_m, mu_kgm2=mu, J_com_kgm2=J,
                       grav_Nm=g * (a.T @ m), K_abs_Nm_per_rad=K_abs, B_Nms_per_rad=B,
                       K_relax_Nm_per_rad=fp.relax_stiffness_ratio * K, relax_time_s=fp.relax_time_s,
                       relax_flow_angle_rad=fp.relax_flow_angle_rad, contact_angle_rad=fp.contact_angle_rad,
                       contact_stiffness_Nm_per_rad=float(fp.contact_stiffness_Nm_per_rad),
                       contact_smoothing_rad=float(fp.contact_smoothing_rad), beta_rayleigh_s=float(fp.beta_rayleigh_s))


# ---------------------------------------------------------------- kinematics
def q_from_theta(theta):
    """Absolute link angles q_i = theta1 + ... + theta_i (eq. 4.3)."""
    return np.cumsum(theta, axis=-1)


def theta_from_q(q):
    return np.diff(q, axis=-1, prepend=0.0)


def joint_positions(theta, fm: FingerModel):
    """Points (..., 4, 2): joint 1, joint 2, joint 3 and the tip, base frame (eq. 2.5 + offset)."""
    q = q_from_theta(theta)
    seg = fm.l_m * np.stack([np.cos(q), np.sin(q)], axis=-1).swapaxes(-1, -2)  # (..., 2, 3)
    pts = np.cumsum(seg, axis=-1).swapaxes(-1, -2)                          # (..., 3, 2)
    origin = np.broadcast_to(np.array([fm.joint1_x_m, 0.0]), pts.shape[:-2] + (1, 2))
    return np.concatenate([origin, origin + pts], axis=-2)


def forward_kinematics(theta, fm: FingerModel):
    """Tip pose (Q_x, Q_y, Theta) in the base frame, eq. 2.5 with the joint-1 offset."""
    q = q_from_theta(theta)
    Qx = fm.joint1_x_m + np.sum(fm.l_m * np.cos(q), axis=-1)
    Qy = np.sum(fm.l_m * np.sin(q), axis=-1)
    return np.stack([Qx, Qy, q[..., 2]], axis=-1)


def inverse_kinematics(Qx, Qy, Theta, fm: FingerModel):
    """Elbow-up inverse kinematics, eq. 2.14–2.23; raises ValueError if unreachable."""
    l1, l2, l3 = fm.l_m
    Px = np.asarray(Qx) - fm.joint1_x_m - l3 * np.cos(Theta)
    Py = np.asarray(Qy) - l3 * np.sin(Theta)
    c2 = (Px**2 + Py**2 - l1**2 - l2**2) / (2 * l1 * l2)
    if np.any(np.abs(c2) > 1):
        raise ValueError("inverse_kinematics: pose out of reach")
    th2 = np.arccos(c2)                                        # eq. 2.14, elbow up (eq. 2.15)
    A, Bc = l1 + l2 * np.cos(th2), l2 * np.sin(th2)
    th1 = np.arctan2(A * Py - Bc * Px, A * Px + Bc * Py)       # eq. 2.22
    th3 = Theta - th1 - th2                                    # eq. 2.23
    return np.stack([th1, th2, th3], axis=-1)


def jacobian(theta, fm: FingerModel):
    """Tip Jacobian dQ/dtheta (eq. 2.26) with the PRBM link lengths; shape (..., 3, 3)."""
    q = q_from_theta(theta)
    ls, lc = fm.l_m * np.sin(q), fm.l_m * np.cos(q)
    # column j sums the links from j onward
    sx = -np.flip(np.cumsum(np.flip(ls, -1), -1), -1)
    cy = np.flip(np.cumsum(np.flip(lc, -1), -1), -1)
    ones = np.ones_like(sx)
    return np.stack([sx, cy, ones], axis=-2)


@njit_inline
def excursion_1(theta0, theta1, theta2, r):
    """Tendon pulled in, Delta(theta) = sum_i r_i theta_i (docs/model.md §2.4), for the relative
    joint angles of one finger (from absolute link angles: ``excursion_1(q0, q1 - q0, q2 - q1, r)``).
    The compiled code calls it; :func:`tendon_excursion` is its array form."""
    return r[0] * theta0 + r[1] * theta1 + r[2] * theta2


def tendon_excursion(theta, fm: FingerModel):
    """Array form of :func:`excursion_1` (theta of shape (..., 3)): the same expression,
    evaluated by numpy."""
    t = np.asarray(theta, dtype=float)
    return excursion_1.py_func(t[..., 0], t[..., 1], t[..., 2], np.asarray(fm.r_m, dtype=float))


# ---------------------------------------------------------------- dynamics
@njit_inline
def link_trig_1(q0, q1, q2):
    """(cos q_j, sin q_j) of the three absolute link angles, and cos / sin of their differences
    by the angle-addition formulas: ((c0, c1, c2), (s0, s1, s2), (c01, c02, c12), (s01, s02, s12))
    with c_jk = cos(q_j - q_k), s_jk = sin(q_j - q_k). Six libm calls for the nine values that
    M(q), g(q) and c(q, q') take at one point (the differences agree with cos / sin of q_j - q_k
    to ~1e-16 absolute)."""
    return link_trig_from(math.cos(q0), math.cos(q1), math.cos(q2), math.sin(q0), math.sin(q1), math.sin(q2))


@njit_inline
def link_trig_from(c0, c1, c2, s0, s1, s2):
    """:func:`link_trig_1` from the six libm values (the lane kernel computes them for a block
    of envs at once, :mod:`sma_grip_env.physics.vecmath`)."""
    return ((c0, c1, c2), (s0, s1, s2),
            (c0 * c1 + s0 * s1, c0 * c2 + s0 * s2, c1 * c2 + s1 * s2),
            (s0 * c1 - c0 * s1, s0 * c2 - c0 * s2, s1 * c2 - c1 * s2))


@njit_inline
def mass_matrix_trig(tr, fm):
    """M(q) of :func:`mass_matrix_1` as a 9-tuple in row order (no array: the hot path
    solves with it directly), from :func:`link_trig_1`'s values."""
    mu, J = fm.mu_kgm2, fm.J_com_kgm2
    # cos is even, so cos(q_k - q_j) = cos(q_j - q_k)
    c01, c02, c12 = tr[2]
    return (mu[0][0] + J[0], mu[0][1] * c01, mu[0][2] * c02,
            mu[1][0] * c01, mu[1][1] + J[1], mu[1][2] * c12,
            mu[2][0] * c02, mu[2][1] * c12, mu[2][2] + J[2])


@njit_inline
def mass_matrix_entries(q0, q1, q2, fm):
    """M(q) of :func:`mass_matrix_trig` at the link angles."""
    return mass_matrix_trig(link_trig_1(q0, q1, q2), fm)


@njit
def mass_matrix_1(q, fm):
    """M(q)_jk = mu_jk cos(q_j - q_k) + J_j delta_jk (one finger, q of shape (3,))."""
    m = mass_matrix_entries(q[0], q[1], q[2], fm)
    M = np.empty((3, 3))
    for j in range(3):
        for k in range(3):
            M[j, k] = m[3 * j + k]
    return M


@njit_inline
def coriolis_trig(tr, v0, v1, v2, fm):
    """c(q, q') of :func:`coriolis_1` as a 3-tuple: c_j = sum_k mu_jk sin(q_j - q_k) q'_k^2
    written out (sin is odd: sin(q_k - q_j) = -sin(q_j - q_k)), from :func:`link_trig_1`'s
    values. The finger ODE subtracts it; :func:`coriolis` is its array form."""
    mu = fm.mu_kgm2
    s01, s02, s12 = tr[3]
    return (mu[0][1] * s01 * v1 * v1 + mu[0][2] * s02 * v2 * v2,
            -mu[1][0] * s01 * v0 * v0 + mu[1][2] * s12 * v2 * v2,
            -mu[2][0] * s02 * v0 * v0 - mu[2][1] * s12 * v1 * v1)


@njit_inline
def coriolis_entries(q0, q1, q2, v0, v1, v2, fm):
    """c(q, q') of :func:`coriolis_trig` at the link angles."""
    return coriolis_trig(link_trig_1(q0, q1, q2), v0, v1, v2, fm)


@njit_inline
def gravity_trig(tr, fm):
    """g(q) of :func:`gravity_1` as a 3-tuple: g_j = dU_g/dq_j = g cos(q_j) sum_i m_i a_ij,
    from :func:`link_trig_1`'s values."""
    c0, c1, c2 = tr[0]
    return fm.grav_Nm[0] * c0, fm.grav_Nm[1] * c1, fm.grav_Nm[2] * c2


@njit_inline
def gravity_entries(q0, q1, q2, fm):
    """g(q) of :func:`gravity_trig` at the link angles (it reads only the cosines)."""
    return gravity_trig(((math.cos(q0), math.cos(q1), math.cos(q2)),), fm)


@njit
def coriolis_1(q, qd, fm):
    """c(q, q') (centripetal terms of the absolute-angle chain) of one finger as an array
    (:func:`coriolis_entries`)."""
    c = coriolis_entries(q[0], q[1], q[2], qd[0], qd[1], qd[2], fm)
    return np.array([c[0], c[1], c[2]])


@njit
def gravity_1(q, fm):
    """g(q) of one finger as an array (:func:`gravity_entries`)."""
    g = gravity_entries(q[0], q[1], q[2], fm)
    return np.array([g[0], g[1], g[2]])


MAXWELL_FLOW_CAP = 30.0  # |(theta - theta_v) / phi| is capped here (sinh(30) ~ 5e12: flow is instant)


@njit_inline
def maxwell_rate_1(strain, tau, phi):
    """Flow rate of the SLS Maxwell dashpot and its slope, for strain = theta - theta_v.

    Linear dashpot (phi = 0): theta_v' = strain / tau. Eyring dashpot (phi > 0):
    theta_v' = (phi / tau) sinh(strain / phi) — the stress-activated flow of polymers: the
    same relaxation time tau for small over-strain (|strain| << phi), exponentially faster
    flow above phi, so the Maxwell torque K_relax (theta - theta_v) saturates near a few
    K_relax phi while the joint moves (a smooth, rate-dependent yield: the pull branch of a
    loop lies above the relaxed curve, the return branch below it, and a bent joint keeps a
    residual that creeps back slowly). Returns (theta_v', d theta_v' / d strain).
    """
    if phi <= 0.0:
        return strain / tau, 1.0 / tau
    u = maxwell_flow_u(strain, phi)
    return maxwell_rate_from(u, math.expm1(abs(u)), tau, phi)


@njit_inline
def maxwell_flow_u(strain, phi):
    """The Eyring dashpot's argument u = strain / phi, capped at +-:data:`MAXWELL_FLOW_CAP`."""
    return min(max(strain / phi, -MAXWELL_FLOW_CAP), MAXWELL_FLOW_CAP)


@njit_inline
def maxwell_rate_from(u, m, tau, phi):
    """:func:`maxwell_rate_1` (phi > 0) from u (:func:`maxwell_flow_u`) and m = expm1(|u|)."""
    # sinh and cosh from one expm1 of |u| (no cancellation near u = 0 nor in m + 1): with
    # m = e^|u| - 1, sinh |u| = m (m + 2) / (2 (m + 1)), cosh u = 1 + m^2 / (2 (m + 1)), sinh
    # odd; within a few ulp of libm's
    r = 0.5 * m / (m + 1.0)
    return phi / tau * math.copysign(r * (m + 2.0), u), (1.0 + r * m) / tau


@njit_inline
def contact_torque_1(theta, theta_c, k_c, w_c):
    """Torque of the unilateral stop at the contact angle and its slope, for one joint
    (docs/model.md §2.10): with penetration p = theta - theta_c,

        tau_c = 0 (p <= 0),   k_c p^2 / (2 w_c) (0 < p < w_c),   k_c (p - w_c / 2) (p >= w_c),

    pushing the joint back (it enters the joint torque with a minus sign). C1 in p: the
    stiff integrator sees no jump in force, only in its slope at the onset. Returns
    (tau_c, d tau_c / d theta)."""
    p = theta - theta_c
    if p <= 0.0:
        return 0.0, 0.0
    if p < w_c:
        return k_c * p * p / (2.0 * w_c), k_c * p / w_c
    return k_c * (p - 0.5 * w_c), k_c


def contact_energy(theta, fm: FingerModel):
    """Potential of the contact stops, sum_i U_c(theta_i - theta_c,i) with dU_c/dp = tau_c:
    k_c p^3 / (6 w_c) below w_c, k_c ((p - w_c/2)^2 / 2 + w_c^2 / 24) above."""
    p = np.maximum(np.asarray(theta) - np.asarray(fm.contact_angle_rad), 0.0)
    k, w = fm.contact_stiffness_Nm_per_rad, fm.contact_smoothing_rad
    U = np.where(p < w, k * p**3 / (6 * w), k * ((p - w / 2) ** 2 / 2 + w**2 / 24))
    return np.sum(U, axis=-1)


def contact_torque(theta, fm: FingerModel):
    """Array form of :func:`contact_torque_1`, shape (..., 3)."""
    p = np.maximum(np.asarray(theta) - np.asarray(fm.contact_angle_rad), 0.0)
    k, w = fm.contact_stiffness_Nm_per_rad, fm.contact_smoothing_rad
    return np.where(p < w, k * p**2 / (2 * w), k * (p - w / 2))


@njit_inline
def inv3_entries(m):
    """Inverse of a 3x3 matrix given as a row-order 9-tuple, by the adjugate, as a 9-tuple
    (the mass matrix is SPD, never singular)."""
    a, b, c, d, e, f, g, h, i = m
    A = e * i - f * h
    B = -(d * i - f * g)
    C = d * h - e * g
    det = a * A + b * B + c * C
    return (A / det, -(b * i - c * h) / det, (b * f - c * e) / det,
            B / det, (a * i - c * g) / det, -(a * f - c * d) / det,
            C / det, -(a * h - b * g) / det, (a * e - b * d) / det)


@njit
def _mass_many(q, fm):
    out = np.empty((q.shape[0], 3, 3))
    for e in range(q.shape[0]):
        out[e] = mass_matrix_1(q[e], fm)
    return out


@njit
def _vec_many(kind, q, qd, fm):
    out = np.empty((q.shape[0], 3))
    for e in range(q.shape[0]):
        out[e] = coriolis_1(q[e], qd[e], fm) if kind == 1 else gravity_1(q[e], fm)
    return out


def _call(kind, q, qd, fm):
    q = np.asarray(q, dtype=float)
    qd = np.zeros_like(q) if qd is None else np.broadcast_to(np.asarray(qd, dtype=float), q.shape)
    qf = np.ascontiguousarray(q.reshape(-1, 3))
    flat = _mass_many(qf, fm) if kind == 0 else _vec_many(kind, qf, np.ascontiguousarray(qd.reshape(-1, 3)), fm)
    return flat.reshape(q.shape[:-1] + flat.shape[1:])


def mass_matrix(q, fm: FingerModel):
    """Array form of :func:`mass_matrix_1`; shape (..., 3, 3)."""
    return _call(0, q, None, fm)


def coriolis(q, qd, fm: FingerModel):
    """Array form of :func:`coriolis_1`."""
    return _call(1, q, qd, fm)


def gravity_torque(q, fm: FingerModel):
    """Array form of :func:`gravity_1`."""
    return _call(2, q, None, fm)


def tendon_generalized_force(F_N, fm: FingerModel):
    """Q = A^T r F: the tendon force's generalized force in absolute coordinates (eq. 4.49)."""
    return (np.asarray(F_N)[..., None] * fm.r_m) @ A_THETA_FROM_Q


def kinetic_energy(q, qd, fm: FingerModel):
    M = mass_matrix(q, fm)
    return 0.5 * np.einsum("...i,...ij,...j->...", qd, M, qd)


def potential_energy(q, fm: FingerModel):
    """Elastic (eq. 4.13) plus gravitational (eq. 4.12) energy, plus the contact stops'
    (docs/model.md §2.10); zero at q = 0."""
    theta = theta_from_q(q)
    U = 0.5 * np.sum(fm.K_Nm_per_rad * theta**2, axis=-1) + np.sum(fm.grav_Nm * np.sin(q), axis=-1)
    return U + contact_energy(theta, fm) if fm.contact_stiffness_Nm_per_rad > 0 else U


@njit_inline
def static_equilibrium_1(force_fn, fargs, theta0, fm, tol=1e-12, max_iter=60):
    """Joint angles where flexure stiffness and gravity balance the tendon (one finger).

    Solves K theta + dU_g/dtheta + tau_c(theta) = r F(Delta(theta)) by Newton's method
    (tau_c: the contact stops, :func:`contact_torque_1`), where the
    compiled ``force_fn(excursion_m, *fargs) -> (F_N, dF/d(excursion))`` is the tendon
    force law (relaxed flexures: the Maxwell branch carries no static load). Raises
    RuntimeError if Newton does not converge or meets a non-finite value.
    """
    theta, ok = static_equilibrium_status_1(force_fn, fargs, theta0, fm, tol, max_iter)
    if not ok:
        raise RuntimeError("static_equilibrium_1 did not converge (or met a non-finite value)")
    return theta


@njit_inline
def static_equilibrium_status_1(force_fn, fargs, theta0, fm, tol=1e-12, max_iter=60):
    """:func:`static_equilibrium_1` without raising: returns (theta, converged). The env
    kernels use it (an exception on a worker thread of the threaded vector step would be
    lost) and turn a failure into a non-finite state."""
    theta = theta0.copy()
    jac = np.empty((3, 3))
    res = np.empty(3)
    for _ in range(max_iter):
        q0 = theta[0]
        q1 = q0 + theta[1]
        q2 = q1 + theta[2]
        s = gravity_entries(q0, q1, q2, fm)
        ds = (-fm.grav_Nm[0] * math.sin(q0), -fm.grav_Nm[1] * math.sin(q1), -fm.grav_Nm[2] * math.sin(q2))
        exc = excursion_1(theta[0], theta[1], theta[2], fm.r_m)
        F, dF = force_fn(exc, *fargs)
        for i in range(3):
            # d U_g / d theta_i = sum_{j >= i} g_j(q_j)
            gi = 0.0
            for j in range(i, 3):
                gi += s[j]
            res[i] = fm.K_Nm_per_rad[i] * theta[i] + gi - fm.r_m[i] * F
            for k in range(3):
                dg = 0.0
                for j in range(max(i, k), 3):
                    dg += ds[j]
                jac[i, k] = dg - fm.r_m[i] * fm.r_m[k] * dF
            jac[i, i] += fm.K_Nm_per_rad[i]
            if fm.contact_stiffness_Nm_per_rad > 0.0:
                tc, dtc = contact_torque_1(theta[i], fm.contact_angle_rad[i], fm.contact_stiffness_Nm_per_rad,
                                           fm.contact_smoothing_rad)
                res[i] += tc
                jac[i, i] += dtc
        for i in range(3):
            if not math.isfinite(res[i]):
                return theta, False
            for k in range(3):
                if not math.isfinite(jac[i, k]):
                    return theta, False
        step = np.linalg.solve(jac, res)
        theta -= step
        if np.max(np.abs(step)) < tol:
            return theta, True
    return theta, False


@njit
def _constant_force_1(excursion, F):
    return F, 0.0


@njit
def _equilibrium_constant_force_many(F, theta0, fm):
    out = np.empty_like(theta0)
    for e in range(F.shape[0]):
        out[e] = static_equilibrium_1(_constant_force_1, (F[e],), theta0[e], fm)
    return out


def static_equilibrium_under_force(F_N, fm: FingerModel, theta0=None):
    """Equilibrium joint angles under a constant tendon force F (any batch shape of F)."""
    F = np.asarray(F_N, dtype=float)
    guess = np.zeros(F.shape + (3,)) if theta0 is None else np.broadcast_to(theta0, F.shape + (3,))
    out = _equilibrium_constant_force_many(np.ascontiguousarray(F.reshape(-1)),
                                           np.ascontiguousarray(guess.reshape(-1, 3), dtype=float), fm)
    return out.reshape(F.shape + (3,))
