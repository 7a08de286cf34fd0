"""Fixed-step one-step methods for y' = f(t, y, *args), compiled with numba.

They take a right-hand side and never know about SMAs. ``f``, ``jac`` and ``dfdt`` are
numba-compiled functions of ``(t, y, *args)`` (``args`` a tuple) returning dy/dt (n,),
an approximation of df/dy (n, n), and the explicit time derivative df/dt (n,); ``y`` is
one state vector (batches loop over these steppers inside compiled code). Each call of
``f``, ``jac`` and ``dfdt`` must return a **fresh array** that it does not keep: the
steppers overwrite them in place (e.g. never return ``y`` itself or a cached matrix).

* :func:`euler_step`, :func:`rk4_step` — explicit; conditionally stable.
* :func:`ros2_step` — the two-stage Rosenbrock-W method ROS2 of Verwer, Spee, Blom &
  Hundsdorfer (SIAM J. Sci. Comput. 20, 1999), gamma = 1 + 1/sqrt(2): L-stable, and of
  order 2 for *any* Jacobian approximation (a W-method), so ``jac`` may omit small terms.
  Non-autonomous problems are treated with t as an extra state (the f_t terms).
* :func:`implicit_euler_step` — linearly implicit (Rosenbrock) Euler: L-stable, order 1.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from ..physics._jit import njit, njit_inline

ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
METHODS = {"ros2": 0, "implicit_euler": 1, "rk4": 2, "euler": 3}
Integrator = enum.IntEnum("Integrator", METHODS)
"""A finger integrator by name (``Integrator.ros2``, ``Integrator[scene.integrator]``): what
:func:`step_by_method` dispatches on. Compiled callers get the member from Python or as a
global, so every caller shares one numba type for it."""


@njit
def lu_factor_small(A):
    """Gaussian elimination with partial pivoting of a small dense A: returns (LU, piv), the
    multipliers below the diagonal (as computed at each column, not permuted afterwards),
    U on and above it, and the pivot row chosen at each column."""
    return _lu_factor_inplace(A.copy())


@njit
def _lu_factor_inplace(M):
    n = M.shape[0]
    piv = np.empty(n, dtype=np.int64)
    for c in range(n):
        p = c
        big = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > big:
                big = abs(M[r, c])
                p = r
        piv[c] = p
        if p != c:
            for k in range(c, n):
                M[c, k], M[p, k] = M[p, k], M[c, k]
        inv = 1.0 / M[c, c]
        for r in range(c + 1, n):
            fac = M[r, c] * inv
            M[r, c] = fac
            if fac != 0.0:
                for k in range(c + 1, n):
                    M[r, k] -= fac * M[c, k]
    return M, piv


@njit
def lu_solve_factored(LU, piv, b):
    """x = A^-1 b from :func:`lu_factor_small` (for finite b, the same result as eliminating b
    with A: zero multipliers are applied, not skipped)."""
    return _lu_solve_inplace(LU, piv, b.copy())


@njit
def _lu_solve_inplace(LU, piv, x):
    n = x.shape[0]
    for c in range(n):
        p = piv[c]
        if p != c:
            x[c], x[p] = x[p], x[c]
        xc = x[c]
        for r in range(c + 1, n):
            x[r] -= LU[r, c] * xc
    for c in range(n - 1, -1, -1):
        s = x[c]
        for k in range(c + 1, n):
            s -= LU[c, k] * x[k]
        x[c] = s / LU[c, c]
    return x


@njit
def lu_solve_small(A, b):
    """Solve A x = b for a small dense A by Gaussian elimination with partial pivoting."""
    LU, piv = lu_factor_small(A)
    return lu_solve_factored(LU, piv, b)


@njit_inline
def euler_step(f, jac, dfdt, t, y, h, args):
    return y + h * f(t, y, *args)


@njit_inline
def rk4_step(f, jac, dfdt, t, y, h, args):
    k1 = f(t, y, *args)
    k2 = f(t + 0.5 * h, y + 0.5 * h * k1, *args)
    k3 = f(t + 0.5 * h, y + 0.5 * h * k2, *args)
    k4 = f(t + h, y + h * k3, *args)
    return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit_inline
def dense_w_factor(J, gh):
    """W = I - gh J for a dense Jacobian (overwritten), factored by :func:`lu_factor_small`'s
    elimination: the linear solve :func:`ros2_step` uses."""
    n = J.shape[0]
    for i in range(n):
        for j in range(n):
            J[i, j] *= -gh
        J[i, i] += 1.0
    return _lu_factor_inplace(J)


@njit_inline
def dense_w_solve(F, x):
    """x <- W^-1 x in place for W factored by :func:`dense_w_factor`."""
    _lu_solve_inplace(F[0], F[1], x)


@njit_inline
def _ros2_stage1(w_factor, w_solve, Jop, ft, k1, h):
    """ROS2's first stage in place: ft <- g h f_t, k1 <- W^-1 (f + g h f_t); returns the factored W."""
    n = k1.shape[0]
    gh = ROS2_GAMMA * h
    F = w_factor(Jop, gh)
    for i in range(n):
        ft[i] *= gh
        k1[i] += ft[i]
    w_solve(F, k1)
    return F


@njit_inline
def _ros2_k2(k2, k1, ft):
    """The second stage's right-hand side before the solve, one entry: k2 - 2 k1 - g h f_t."""
    return k2 - 2.0 * k1 - ft


@njit_inline
def _ros2_update(y, h, k1, k2):
    """The step's result, one entry: y + 3/2 h k1 + 1/2 h k2."""
    return y + 1.5 * h * k1 + 0.5 * h * k2


@njit_inline
def _ros2_point(y, h, k1, ys):
    """The second stage's point ys = y + h k1."""
    for i in range(y.shape[0]):
        ys[i] = y[i] + h * k1[i]


@njit_inline
def _ros2_stage2(F, w_solve, k1, ft, k2, y, h, out):
    """ROS2's second stage and update from k2 = f(t + h, ys): k2 <- W^-1 (k2 - 2 k1 - g h f_t),
    out <- y + 3/2 h k1 + 1/2 h k2 (``out`` may be ``y``)."""
    n = y.shape[0]
    for i in range(n):
        k2[i] = _ros2_k2(k2[i], k1[i], ft[i])
    w_solve(F, k2)
    for i in range(n):
        out[i] = _ros2_update(y[i], h, k1[i], k2[i])


# ROS2's stage formulas on 9-tuples: what the lane kernel (sma_grip_env.envs.lanes) runs for
# each env of a block; entry by entry the operations of _ros2_stage1 / _ros2_point / _ros2_stage2
@njit_inline
def ros2_stage1_t(k1, ft, gh):
    """(g h f_t, f + g h f_t) of :func:`_ros2_stage1` before its solve, on 9-tuples."""
    g = (ft[0] * gh, ft[1] * gh, ft[2] * gh, ft[3] * gh, ft[4] * gh, ft[5] * gh, ft[6] * gh, ft[7] * gh, ft[8] * gh)
    return g, (k1[0] + g[0], k1[1] + g[1], k1[2] + g[2], k1[3] + g[3], k1[4] + g[4], k1[5] + g[5], k1[6] + g[6],
               k1[7] + g[7], k1[8] + g[8])


@njit_inline
def ros2_point_t(y, h, k1):
    """The second stage's point y + h k1 (:func:`_ros2_point`) on 9-tuples."""
    return (y[0] + h * k1[0], y[1] + h * k1[1], y[2] + h * k1[2], y[3] + h * k1[3], y[4] + h * k1[4],
            y[5] + h * k1[5], y[6] + h * k1[6], y[7] + h * k1[7], y[8] + h * k1[8])


@njit_inline
def ros2_k2_t(k2, k1, ft):
    """:func:`_ros2_k2` on 9-tuples."""
    return (_ros2_k2(k2[0], k1[0], ft[0]), _ros2_k2(k2[1], k1[1], ft[1]), _ros2_k2(k2[2], k1[2], ft[2]),
            _ros2_k2(k2[3], k1[3], ft[3]), _ros2_k2(k2[4], k1[4], ft[4]), _ros2_k2(k2[5], k1[5], ft[5]),
            _ros2_k2(k2[6], k1[6], ft[6]), _ros2_k2(k2[7], k1[7], ft[7]), _ros2_k2(k2[8], k1[8], ft[8]))


@njit_inline
def ros2_update_t(y, h, k1, k2):
    """:func:`_ros2_update` on 9-tuples."""
    return (_ros2_update(y[0], h, k1[0], k2[0]), _ros2_update(y[1], h, k1[1], k2[1]),
            _ros2_update(y[2], h, k1[2], k2[2]), _ros2_update(y[3], h, k1[3], k2[3]),
            _ros2_update(y[4], h, k1[4], k2[4]), _ros2_update(y[5], h, k1[5], k2[5]),
            _ros2_update(y[6], h, k1[6], k2[6]), _ros2_update(y[7], h, k1[7], k2[7]),
            _ros2_update(y[8], h, k1[8], k2[8]))


@njit_inline
def _ros2_from(w_factor, w_solve, Jop, ft, k1, f, t, y, h, args):
    """ROS2 from its first stage's evaluations at (t, y): the Jacobian ``Jop`` (in whatever
    form ``w_factor(Jop, g h)`` factors W = I - g h J from; ``w_solve(F, x)`` then overwrites x
    by W^-1 x), ft = f_t and k1 = f (both overwritten); see :func:`ros2_step`."""
    F = _ros2_stage1(w_factor, w_solve, Jop, ft, k1, h)
    ys = np.empty(y.shape[0])
    _ros2_point(y, h, k1, ys)
    k2 = f(t + h, ys, *args)
    _ros2_stage2(F, w_solve, k1, ft, k2, y, h, ys)
    return ys


@njit_inline
def ros2_step_w_into(stage_into, w_factor, w_solve, f_into, t, y, h, args, work):
    """:func:`ros2_step_w` in place and without allocation: y <- y+. ``stage_into(k1, ft, t, y,
    *args)`` writes f and f_t into its first two arguments and returns the Jacobian in the
    model's form, ``f_into(out, t, y, *args)`` writes f into ``out``; ``work`` is a (4, n)
    scratch array (k1, f_t, the stage point, k2). The same operations in the same order as
    :func:`ros2_step_w`, so the same numbers."""
    Jop = stage_into(work[0], work[1], t, y, *args)
    ros2_step_from_stage_into(Jop, w_factor, w_solve, f_into, t, y, h, args, work)


@njit_inline
def ros2_step_from_stage_into(Jop, w_factor, w_solve, f_into, t, y, h, args, work):
    """:func:`ros2_step_w_into` from its first stage, made by the caller: f and f_t in
    ``work[0]``, ``work[1]``, the Jacobian ``Jop``."""
    k1, ft, ys, k2 = work[0], work[1], work[2], work[3]
    F = _ros2_stage1(w_factor, w_solve, Jop, ft, k1, h)
    _ros2_point(y, h, k1, ys)
    f_into(k2, t + h, ys, *args)
    _ros2_stage2(F, w_solve, k1, ft, k2, y, h, y)


@njit_inline
def ros2_step(f, jac, dfdt, t, y, h, args):
    """One ROS2 step, W = I - g h J, f_t = df/dt:

    W k1 = f(t, y) + g h f_t;  W k2 = f(t + h, y + h k1) - 2 k1 - g h f_t;
    y+ = y + 3/2 h k1 + 1/2 h k2.

    W is factored once for both stages. The arrays that ``f``, ``jac`` and ``dfdt`` return
    are fresh, so they are overwritten in place (the step allocates only its stage point
    and the pivots; the operations and their order are those of the formulas above).
    """
    return _ros2_from(dense_w_factor, dense_w_solve, jac(t, y, *args), dfdt(t, y, *args), f(t, y, *args),
                      f, t, y, h, args)


@njit_inline
def ros2_step_fused(stage, f, t, y, h, args):
    """:func:`ros2_step` with the first stage's three evaluations from one call,
    ``stage(t, y, *args) -> (f, J, f_t)`` (a model that shares their terms computes them
    once); the same numbers when ``stage`` returns what ``f``, ``jac`` and ``dfdt`` would."""
    k1, W, ft = stage(t, y, *args)
    return _ros2_from(dense_w_factor, dense_w_solve, W, ft, k1, f, t, y, h, args)


@njit_inline
def ros2_step_w(stage, w_factor, w_solve, f, t, y, h, args):
    """:func:`ros2_step_fused` with the model's own linear solve: ``stage`` returns (f, Jop,
    f_t) with the Jacobian in a form of the model's choosing, ``w_factor(Jop, g h)`` factors
    W = I - g h J from it and ``w_solve(F, x)`` overwrites x by W^-1 x (a structured Jacobian
    solved by block elimination instead of a dense LU: the same method, W-solves equal to
    round-off)."""
    k1, Jop, ft = stage(t, y, *args)
    return _ros2_from(w_factor, w_solve, Jop, ft, k1, f, t, y, h, args)


@njit_inline
def implicit_euler_step(f, jac, dfdt, t, y, h, args):
    """Linearly implicit Euler: (I - h J) k = f(t, y) + h f_t; y+ = y + h k."""
    n = y.shape[0]
    W = -h * jac(t, y, *args)
    for i in range(n):
        W[i, i] += 1.0
    return y + h * lu_solve_small(W, f(t, y, *args) + h * dfdt(t, y, *args))


@njit_inline
def step_by_method(method, f, jac, dfdt, t, y, h, args):
    """Dispatch on an :class:`Integrator`."""
    if method == Integrator.ros2:
        return ros2_step(f, jac, dfdt, t, y, h, args)
    if method == Integrator.implicit_euler:
        return implicit_euler_step(f, jac, dfdt, t, y, h, args)
    if method == Integrator.rk4:
        return rk4_step(f, jac, dfdt, t, y, h, args)
    return euler_step(f, jac, dfdt, t, y, h, args)
