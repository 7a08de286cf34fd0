"""The finger ODE driven by the tendon (docs/model.md §2.5, §2.8, §2.10, §5.3).

y = (q, q', [theta_v]): the absolute link angles, their rates and, with the flexure
relaxation on, the internal angles of the standard-linear-solid flexures. :func:`finger_rhs`
is dy/dt with the austenite fraction linear over a sub-step (the splitting of
docs/model.md §5.1), :func:`finger_jac` the stiff part of its Jacobian and
:func:`finger_dfdt` its explicit time derivative: the three functions the integrators of
:mod:`sma_grip_env.integrators` take. The terms are the compiled leaves of
:mod:`~sma_grip_env.physics.finger` (M, c, g, the contact stops, the Maxwell rate, the
excursion) and the force law of :mod:`~sma_grip_env.physics.tendon`.
"""

from __future__ import annotations

import numpy as np

from . import finger as fg
from . import tendon as td
from ._jit import njit, njit_inline


@njit_inline
def _solve3(M, b0, b1, b2):
    """x = M^-1 b for a 3x3 M given as a row-order 9-tuple (Cramer's rule; M is the SPD
    mass matrix of :func:`physics.finger.mass_matrix_entries`)."""
    a, b, c, d, e, f, g, h, i = M
    A = e * i - f * h
    B = f * g - d * i
    C = d * h - e * g
    det = a * A + b * B + c * C
    x0 = (b0 * A + b * (f * b2 - b1 * i) + c * (b1 * h - e * b2)) / det
    x1 = (a * (b1 * i - f * b2) + b0 * B + c * (d * b2 - b1 * g)) / det
    x2 = (a * (e * b2 - b1 * h) + b * (b1 * g - d * b2) + b0 * C) / det
    return x0, x1, x2


@njit_inline
def _point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax):
    """What the right-hand side, its Jacobian and its time derivative share at (t, y) (xi
    linear over [t_a, t_a + h]): the joint angles, the tendon force with its two slopes
    (:func:`physics.tendon.tendon_1`), M(q) (row-order 9-tuple), each joint's contact torque
    and slope (zeros without stops), each Maxwell branch's rate and slope (zeros without
    relaxation; the linear dashpot's are not needed here) and the links' trigonometry
    (:func:`physics.finger.link_trig_1`, for g(q) and c(q, q')). Computed once per point by
    :func:`finger_stage_1`, once per call by the three functions alone: the same numbers."""
    xi = xi_a + (t - t_a) / h * (xi_b - xi_a)
    return _point_from(y, td.tendon_1(fg.excursion_1(y[0], y[1] - y[0], y[2] - y[1], fm.r_m), xi, fo), fm, relax)


@njit_inline
def _point_from(y, Fr, fm, relax):
    """:func:`_point_1` with the tendon force and its slopes ``Fr`` (:func:`physics.tendon.tendon_1`
    at the point) given."""
    th0, th1, th2 = y[0], y[1] - y[0], y[2] - y[1]
    w0 = w1 = w2 = (0.0, 0.0)
    if relax and fm.relax_flow_angle_rad > 0.0:
        w0 = fg.maxwell_rate_1(th0 - y[6], fm.relax_time_s, fm.relax_flow_angle_rad)
        w1 = fg.maxwell_rate_1(th1 - y[7], fm.relax_time_s, fm.relax_flow_angle_rad)
        w2 = fg.maxwell_rate_1(th2 - y[8], fm.relax_time_s, fm.relax_flow_angle_rad)
    return point_terms(th0, th1, th2, Fr, fg.link_trig_1(y[0], y[1], y[2]), (w0, w1, w2), fm)


@njit_inline
def point_terms(th0, th1, th2, Fr, tr, w, fm):
    """The shared terms of :func:`_point_1` from the joint angles, the tendon force ``Fr``, the
    links' trigonometry ``tr`` (:func:`physics.finger.link_trig_1`) and the Maxwell branches'
    rates ``w``: M(q) and the contact stops. The lane kernel (:mod:`sma_grip_env.envs.lanes`)
    calls it with ``tr`` and ``w`` from transcendentals it computed for a block of envs."""
    M = fg.mass_matrix_trig(tr, fm)
    c0 = c1 = c2 = (0.0, 0.0)
    if fm.contact_stiffness_Nm_per_rad > 0.0:
        thc, k_c, w_c = fm.contact_angle_rad, fm.contact_stiffness_Nm_per_rad, fm.contact_smoothing_rad
        c0 = fg.contact_torque_1(th0, thc[0], k_c, w_c)
        c1 = fg.contact_torque_1(th1, thc[1], k_c, w_c)
        c2 = fg.contact_torque_1(th2, thc[2], k_c, w_c)
    return th0, th1, th2, Fr, M, (c0, c1, c2), w, tr


@njit_inline
def _rhs_at(y, pt, fm, coriolis, relax):
    """dy/dt (see :func:`finger_rhs`) from the shared terms ``pt`` of :func:`_point_1`, a fresh array."""
    out = np.empty(y.shape[0])
    _rhs_into(out, y, pt, fm, coriolis, relax)
    return out


@njit_inline
def _rhs_into(out, y, pt, fm, coriolis, relax):
    """:func:`_rhs_at` written into ``out`` (not ``y``): :func:`rhs_t` on the entries of ``y``."""
    if relax:
        r = rhs_t((y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8]), pt, fm, coriolis, True)
        for j in range(9):
            out[j] = r[j]
    else:
        r = rhs_t((y[0], y[1], y[2], y[3], y[4], y[5], 0.0, 0.0, 0.0), pt, fm, coriolis, False)
        for j in range(6):
            out[j] = r[j]


@njit_inline
def rhs_t(y, pt, fm, coriolis, relax):
    """dy/dt (see :func:`finger_rhs`) from the shared terms ``pt`` of :func:`_point_1` on values:
    ``y`` a 9-tuple (its last three entries unused without relaxation), a 9-tuple returned (its
    last three 0 without relaxation). :func:`_rhs_into` is its in-place form, the lane kernel
    (:mod:`sma_grip_env.envs.lanes`) calls it across envs."""
    th0, th1, th2, Fr, M, c, w, tr = pt
    F = Fr[0]
    q0, q1, q2 = y[0], y[1], y[2]
    v0, v1, v2 = y[3], y[4], y[5]
    t0, t1, t2 = fm.r_m[0] * F, fm.r_m[1] * F, fm.r_m[2] * F
    if relax:
        t0 -= fm.K_relax_Nm_per_rad[0] * (th0 - y[6])
        t1 -= fm.K_relax_Nm_per_rad[1] * (th1 - y[7])
        t2 -= fm.K_relax_Nm_per_rad[2] * (th2 - y[8])
    if fm.contact_stiffness_Nm_per_rad > 0.0:
        # each stop's torque with its stiffness-proportional damping (Rayleigh beta on the
        # stop's tangent stiffness: dissipative only; docs/model.md §2.10)
        t0 -= c[0][0] + fm.beta_rayleigh_s * c[0][1] * v0
        t1 -= c[1][0] + fm.beta_rayleigh_s * c[1][1] * (v1 - v0)
        t2 -= c[2][0] + fm.beta_rayleigh_s * c[2][1] * (v2 - v1)
    Ka, Bd = fm.K_abs_Nm_per_rad, fm.B_Nms_per_rad
    g0, g1, g2 = fg.gravity_trig(tr, fm)
    r0 = t0 - t1 - (Ka[0][0] * q0 + Ka[0][1] * q1 + Ka[0][2] * q2) - (Bd[0][0] * v0 + Bd[0][1] * v1 + Bd[0][2] * v2) \
        - g0
    r1 = t1 - t2 - (Ka[1][0] * q0 + Ka[1][1] * q1 + Ka[1][2] * q2) - (Bd[1][0] * v0 + Bd[1][1] * v1 + Bd[1][2] * v2) \
        - g1
    r2 = t2 - (Ka[2][0] * q0 + Ka[2][1] * q1 + Ka[2][2] * q2) - (Bd[2][0] * v0 + Bd[2][1] * v1 + Bd[2][2] * v2) \
        - g2
    if coriolis:
        c0, c1, c2 = fg.coriolis_trig(tr, v0, v1, v2, fm)
        r0 -= c0
        r1 -= c1
        r2 -= c2
    a0, a1, a2 = _solve3(M, r0, r1, r2)
    z0 = z1 = z2 = 0.0
    if relax:
        if fm.relax_flow_angle_rad > 0.0:
            z0, z1, z2 = w[0][0], w[1][0], w[2][0]
        else:
            z0 = (th0 - y[6]) / fm.relax_time_s
            z1 = (th1 - y[7]) / fm.relax_time_s
            z2 = (th2 - y[8]) / fm.relax_time_s
    return v0, v1, v2, a0, a1, a2, z0, z1, z2


@njit
def point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax):
    """:func:`_point_1` as a compiled call, not inlined: the shared terms for the forms of the
    right-hand side that no integrator's inner loop calls per stage (:func:`finger_jac`,
    :func:`finger_dfdt`: once per step of the implicit methods; :func:`finger_stage_1`,
    :func:`finger_stage_w`: the tests and the stability bench). Inlined, ``_point_1`` (~1,500
    statements of numba IR with the tendon solve) was typed and lowered again inside each of
    them, which was most of their cold compile (docs/benchmarks.md, "The cold compile").
    :func:`finger_rhs` keeps it inlined (RK4 and Euler call it at every stage: through this
    call they ran 3-8 % slower), as do the env step's forms (:func:`finger_stage_w_into`,
    :func:`finger_rhs_into`; :func:`finger_stage_w_from_into` inlines :func:`_point_from`).
    The same numbers either way."""
    return _point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax)


@njit
def finger_rhs(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """dy/dt of y = (q, q', [theta_v]) (eq. 4.36 + SLS flexures), xi linear over [t_a, t_a + h].

    M(q) q'' = A^T tau - K_abs q - B q' - g(q) - c(q, q'), tau = r F - K_relax (theta - theta_v)
    - tau_c(theta, theta') (the contact stops with their Rayleigh damping);
    theta_v' = (theta - theta_v) / relax_time_s, or the Eyring flow law of
    :func:`physics.finger.maxwell_rate_1` when the preset sets a flow angle.
    """
    return _rhs_at(y, _point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax), fm, coriolis, relax)


@njit
def finger_rhs_into(out, t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """:func:`finger_rhs` written into ``out`` (an array other than ``y``): no allocation."""
    _rhs_into(out, y, _point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax), fm, coriolis, relax)


@njit_inline
def _add_tridiag(M9, k, s):
    """M + s A^T diag(k) A for a row-order 9-tuple M (A = d theta / d q)."""
    return (M9[0] + s * (k[0] + k[1]), M9[1] - s * k[1], M9[2],
            M9[3] - s * k[1], M9[4] + s * (k[1] + k[2]), M9[5] - s * k[2],
            M9[6], M9[7] - s * k[2], M9[8] + s * k[2])


@njit_inline
def _jac_blocks(pt, fm, relax):
    """The blocks of :func:`finger_jac` from the shared terms ``pt`` of :func:`_point_1`:
    (M, Kq, Bd, Kr, g, relax) with J = [[0, I, 0], [-M^-1 Kq, -M^-1 Bd, M^-1 A^T diag(Kr)],
    [diag(g) A, 0, -diag(g)]] (the last block row and column only with ``relax``); M, Kq and
    Bd row-order 9-tuples, Kr and g 3-tuples (g zeros without relaxation)."""
    _, _, _, Fr, M, c, w, _ = pt
    dF = -Fr[1]
    sv = (fm.r_m[0] - fm.r_m[1], fm.r_m[1] - fm.r_m[2], fm.r_m[2])
    Kr = fm.K_relax_Nm_per_rad
    # the stops' tangent stiffness adds to the Maxwell branch's place in Kq (same A^T diag A
    # shape); their damping beta k_c' to B below (zeros without stops)
    Kc = (c[0][1], c[1][1], c[2][1])
    Ka = fm.K_abs_Nm_per_rad
    # Kq = K_abs + dF s s^T + A^T diag(Kr) A, the last tridiagonal:
    # (Kr0 + Kr1, -Kr1, 0; -Kr1, Kr1 + Kr2, -Kr2; 0, -Kr2, Kr2)
    Kq = ((Ka[0][0] + dF * sv[0] * sv[0]) + (Kr[0] + Kr[1]), (Ka[0][1] + dF * sv[0] * sv[1]) - Kr[1],
          Ka[0][2] + dF * sv[0] * sv[2],
          (Ka[1][0] + dF * sv[1] * sv[0]) - Kr[1], (Ka[1][1] + dF * sv[1] * sv[1]) + (Kr[1] + Kr[2]),
          (Ka[1][2] + dF * sv[1] * sv[2]) - Kr[2],
          Ka[2][0] + dF * sv[2] * sv[0], (Ka[2][1] + dF * sv[2] * sv[1]) - Kr[2],
          (Ka[2][2] + dF * sv[2] * sv[2]) + Kr[2])
    B0 = fm.B_Nms_per_rad
    Bd = (B0[0][0], B0[0][1], B0[0][2], B0[1][0], B0[1][1], B0[1][2], B0[2][0], B0[2][1], B0[2][2])
    if fm.contact_stiffness_Nm_per_rad > 0.0:
        Kq = _add_tridiag(Kq, Kc, 1.0)
        Bd = _add_tridiag(Bd, Kc, fm.beta_rayleigh_s)
    # theta_v' = g(A q - theta_v), g' = 1 / tau (linear dashpot) or cosh(...) / tau (Eyring)
    g = (0.0, 0.0, 0.0)
    if relax:
        if fm.relax_flow_angle_rad > 0.0:
            g = (w[0][1], w[1][1], w[2][1])
        else:
            g = (1.0 / fm.relax_time_s, 1.0 / fm.relax_time_s, 1.0 / fm.relax_time_s)
    return M, Kq, Bd, (Kr[0], Kr[1], Kr[2]), g, relax


@njit_inline
def _jac_at(y, pt, fm, relax):
    """The Jacobian of :func:`finger_jac` from the shared terms ``pt`` of :func:`_point_1`:
    the blocks of :func:`_jac_blocks` assembled as a dense matrix."""
    M, Kq, Bd, Kr, g, _ = _jac_blocks(pt, fm, relax)
    n = y.shape[0]
    Minv = fg.inv3_entries(M)
    J = np.zeros((n, n))
    for i in range(3):
        J[i, 3 + i] = 1.0
        for k in range(3):
            a = 0.0
            b = 0.0
            for j in range(3):
                a += Minv[3 * i + j] * Kq[3 * j + k]
                b += Minv[3 * i + j] * Bd[3 * j + k]
            J[3 + i, k] = -a
            J[3 + i, 3 + k] = -b
    if relax:
        # d q''/d theta_v = M^-1 A^T diag(Kr); A^T diag(Kr) = (Kr0, -Kr1, 0; 0, Kr1, -Kr2; 0, 0, Kr2)
        for i in range(3):
            J[3 + i, 6] = Minv[3 * i] * Kr[0]
            J[3 + i, 7] = -Minv[3 * i] * Kr[1] + Minv[3 * i + 1] * Kr[1]
            J[3 + i, 8] = -Minv[3 * i + 1] * Kr[2] + Minv[3 * i + 2] * Kr[2]
        J[6, 0] = g[0]
        J[7, 0] = -g[1]
        J[7, 1] = g[1]
        J[8, 1] = -g[2]
        J[8, 2] = g[2]
        J[6, 6] = -g[0]
        J[7, 7] = -g[1]
        J[8, 8] = -g[2]
    return J


@njit
def finger_jac(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """Approximate Jacobian of :func:`finger_rhs`: the stiff linear part (flexure, tendon and
    damping terms at the current M(q)); gravity and Coriolis derivatives are omitted.
    ROS2 is a W-method, so its order does not depend on this approximation.

    With A = d theta/d q and s = A^T r: d q''/d q = -M^-1 (K_abs + A^T diag(K_relax) A
    + dF/d delta s s^T), d q''/d q' = -M^-1 B.
    """
    return _jac_at(y, point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax), fm, relax)


@njit_inline
def _dfdt_at(y, pt, xi_a, xi_b, h, fm):
    """The time derivative of :func:`finger_dfdt` from the shared terms ``pt`` of :func:`_point_1`."""
    out = np.empty(y.shape[0])
    _dfdt_into(out, pt, xi_a, xi_b, h, fm)
    return out


@njit_inline
def _dfdt_into(out, pt, xi_a, xi_b, h, fm):
    """:func:`_dfdt_at` written into ``out`` (:func:`dfdt_t`)."""
    out[:] = 0.0
    out[3], out[4], out[5] = dfdt_t(pt, xi_a, xi_b, h, fm)


@njit_inline
def dfdt_t(pt, xi_a, xi_b, h, fm):
    """The nonzero entries (3, 4, 5: dq''/dt) of :func:`finger_dfdt` from the shared terms ``pt``."""
    Fr, M = pt[3], pt[4]
    dF = Fr[2] * (xi_b - xi_a) / h
    return _solve3(M, (fm.r_m[0] - fm.r_m[1]) * dF, (fm.r_m[1] - fm.r_m[2]) * dF, fm.r_m[2] * dF)


@njit
def finger_dfdt(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """Explicit time derivative of :func:`finger_rhs`: (dq''/dxi) (xi_b - xi_a) / h."""
    return _dfdt_at(y, point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax), xi_a, xi_b, h, fm)


@njit
def finger_stage_1(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """(:func:`finger_rhs`, :func:`finger_jac`, :func:`finger_dfdt`) at one point, their shared
    terms (tendon force and slopes, M(q), contact stops, Maxwell branches) computed once: what
    ROS2's first stage needs (:func:`sma_grip_env.integrators.fixed_step.ros2_step_fused`).
    The same numbers as the three calls."""
    pt = point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax)
    return _rhs_at(y, pt, fm, coriolis, relax), _jac_at(y, pt, fm, relax), _dfdt_at(y, pt, xi_a, xi_b, h, fm)


@njit
def finger_stage_w(t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """:func:`finger_stage_1` with the Jacobian as its blocks (:func:`_jac_blocks`) instead of
    a dense matrix: the first stage of ROS2 with the finger's own W solve
    (:func:`finger_w_factor`, :func:`finger_w_solve`; docs/model.md §5.3)."""
    pt = point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax)
    return _rhs_at(y, pt, fm, coriolis, relax), _jac_blocks(pt, fm, relax), _dfdt_at(y, pt, xi_a, xi_b, h, fm)


@njit
def finger_stage_w_into(k1, ft, t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax):
    """:func:`finger_stage_w` with f and f_t written into ``k1`` and ``ft`` (arrays other than
    ``y``); returns the Jacobian blocks. No allocation: the env step's sub-steps
    (:func:`sma_grip_env.system.finger_step_into`)."""
    pt = _point_1(t, y, xi_a, xi_b, t_a, h, fm, fo, relax)
    _rhs_into(k1, y, pt, fm, coriolis, relax)
    _dfdt_into(ft, pt, xi_a, xi_b, h, fm)
    return _jac_blocks(pt, fm, relax)


@njit
def finger_stage_w_from_into(k1, ft, t, y, xi_a, xi_b, t_a, h, fm, fo, coriolis, relax, Fr):
    """:func:`finger_stage_w_into` at the start of the sub-step (t = t_a, xi = xi_a) with the
    tendon force and its slopes there given (``Fr``): the env step has them already, from the
    stress shift of that sub-step (:func:`sma_grip_env.system.step_env_1`) — the same numbers,
    one tendon solve fewer."""
    pt = _point_from(y, Fr, fm, relax)
    _rhs_into(k1, y, pt, fm, coriolis, relax)
    _dfdt_into(ft, pt, xi_a, xi_b, h, fm)
    return _jac_blocks(pt, fm, relax)


@njit_inline
def finger_w_factor(blocks, s):
    """W = I - s J for the finger's Jacobian blocks (:func:`_jac_blocks`), reduced by block
    elimination to a 3x3 system in the velocity part (docs/model.md §5.3).

    With x = (x_q, x_v, x_th) and b alike, W x = b reads x_q = b_q + s x_v,
    (1 + s g_i) x_th,i = b_th,i + s g_i (A x_q)_i and M x_v + s (Kq x_q + Bd x_v - A^T diag(Kr) x_th)
    = M b_v; eliminating x_q and x_th leaves S x_v = M b_v - s Ke b_q + s A^T (Kr d b_th) with
    d_i = 1 / (1 + s g_i), Ke = Kq - s A^T diag(Kr d g) A and S = M + s Bd + s^2 Ke (Ke = Kq
    without relaxation). S is factored by its adjugate: ~100 flops for what a dense LU of the
    9x9 W does in ~600, and no pivoting branches. Returns what :func:`finger_w_solve` takes."""
    M, Kq, Bd, Kr, g, relax = blocks
    d = (1.0, 1.0, 1.0)
    kd = (0.0, 0.0, 0.0)
    Ke = Kq
    if relax:
        d = (1.0 / (1.0 + s * g[0]), 1.0 / (1.0 + s * g[1]), 1.0 / (1.0 + s * g[2]))
        kd = (Kr[0] * d[0], Kr[1] * d[1], Kr[2] * d[2])
        Ke = _add_tridiag(Kq, (kd[0] * g[0], kd[1] * g[1], kd[2] * g[2]), -s)
    s2 = s * s
    a, b, c = M[0] + s * Bd[0] + s2 * Ke[0], M[1] + s * Bd[1] + s2 * Ke[1], M[2] + s * Bd[2] + s2 * Ke[2]
    dd, e, f = M[3] + s * Bd[3] + s2 * Ke[3], M[4] + s * Bd[4] + s2 * Ke[4], M[5] + s * Bd[5] + s2 * Ke[5]
    gg, hh, ii = M[6] + s * Bd[6] + s2 * Ke[6], M[7] + s * Bd[7] + s2 * Ke[7], M[8] + s * Bd[8] + s2 * Ke[8]
    adj = (e * ii - f * hh, c * hh - b * ii, b * f - c * e,
           f * gg - dd * ii, a * ii - c * gg, c * dd - a * f,
           dd * hh - e * gg, b * gg - a * hh, a * e - b * dd)
    det = a * adj[0] + b * adj[3] + c * adj[6]
    return M, Ke, s, d, g, kd, adj, det, relax


@njit_inline
def finger_w_solve(F, x):
    """x <- W^-1 x in place for W factored by :func:`finger_w_factor` (:func:`finger_w_solve_t` on
    the array's entries)."""
    if F[-1]:
        r = finger_w_solve_t(F, (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]))
        for j in range(9):
            x[j] = r[j]
    else:
        r = finger_w_solve_t(F, (x[0], x[1], x[2], x[3], x[4], x[5], 0.0, 0.0, 0.0))
        for j in range(6):
            x[j] = r[j]


@njit_inline
def finger_w_solve_t(F, x):
    """W^-1 x for W factored by :func:`finger_w_factor`, x a 9-tuple (its last three entries
    unused without relaxation): the solve's equations on values, which a loop over envs keeps
    in registers (``scripts/bench_lanes_w.py``); :func:`finger_w_solve` is its in-place form."""
    M, Ke, s, d, g, kd, adj, det, relax = F
    bq0, bq1, bq2 = x[0], x[1], x[2]
    bv0, bv1, bv2 = x[3], x[4], x[5]
    r0 = (M[0] * bv0 + M[1] * bv1 + M[2] * bv2) - s * (Ke[0] * bq0 + Ke[1] * bq1 + Ke[2] * bq2)
    r1 = (M[3] * bv0 + M[4] * bv1 + M[5] * bv2) - s * (Ke[3] * bq0 + Ke[4] * bq1 + Ke[5] * bq2)
    r2 = (M[6] * bv0 + M[7] * bv1 + M[8] * bv2) - s * (Ke[6] * bq0 + Ke[7] * bq1 + Ke[8] * bq2)
    th0, th1, th2 = x[6], x[7], x[8]
    if relax:
        u0, u1, u2 = kd[0] * th0, kd[1] * th1, kd[2] * th2
        r0 += s * (u0 - u1)
        r1 += s * (u1 - u2)
        r2 += s * u2
    v0 = (adj[0] * r0 + adj[1] * r1 + adj[2] * r2) / det
    v1 = (adj[3] * r0 + adj[4] * r1 + adj[5] * r2) / det
    v2 = (adj[6] * r0 + adj[7] * r1 + adj[8] * r2) / det
    q0, q1, q2 = bq0 + s * v0, bq1 + s * v1, bq2 + s * v2
    if relax:
        th0 = d[0] * (th0 + s * g[0] * q0)
        th1 = d[1] * (th1 + s * g[1] * (q1 - q0))
        th2 = d[2] * (th2 + s * g[2] * (q2 - q1))
    return q0, q1, q2, v0, v1, v2, th0, th1, th2
