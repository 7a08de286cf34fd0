"""Phase kinetics: austenite fraction xi in [0, 1] as a function of temperature history.

Thesis eq. 4.45: xi = 1/2 (1 - cos(pi (T - As) / (Af - As))) between As and Af, the same
curve on heating and cooling.

Hysteretic model (docs/model.md §3.2): xi is kept between the major cooling curve xi_c(T)
(Mf -> Ms, same cosine shape) and the major heating curve xi_h(T) (As -> Af):

    xi_new = clip(xi_old, xi_h(T), xi_c(T))

Since xi_h(T) <= xi_c(T) whenever Mf <= As and Ms <= Af, this is a play (backlash)
operator: rate-independent, continuous in T and in the history, with no jump at a
heating/cooling reversal (xi stays put inside the loop) and no chatter under PWM (a
small back-and-forth of T inside the band leaves xi unchanged). With Ms = Af and
Mf = As the two curves coincide and the rule is exactly eq. 4.45.

The ``*_1`` functions are the scalar, numba-compiled equations used on the hot path;
the functions without the suffix are their numpy ufunc forms (any array shape).
"""

from __future__ import annotations

import math

import numba as nb

from ._jit import njit, njit_inline


@njit
def cosine_curve_1(T, T_start, T_finish):
    """Cosine transformation curve of eq. 4.45: 0 below T_start, 1 above T_finish."""
    s = cosine_curve_arg_1(T, T_start, T_finish)
    # outside the band the cosine is not needed: 0.5 (1 - cos 0) = 0 and 0.5 (1 - cos pi) = 1
    # exactly (cos of the double nearest pi rounds to -1), so these are the formula's values
    return cosine_curve_from_1(s, 0.0 if s == 0.0 or s == 1.0 else math.cos(math.pi * s))


# cosine_curve_1 and cosine_slope_1 in their pieces around the cosine / sine of pi s (the lane
# kernel, envs.lanes, takes those for a block of wires at once, physics.vecmath)
@njit_inline
def cosine_curve_arg_1(T, T_start, T_finish):
    """s = (T - T_start) / (T_finish - T_start) clamped to [0, 1]: the curve's cosine is of pi s."""
    return min(max((T - T_start) / (T_finish - T_start), 0.0), 1.0)


@njit_inline
def cosine_curve_from_1(s, c):
    """:func:`cosine_curve_1` from s (:func:`cosine_curve_arg_1`) and c = cos(pi s) (not read
    at the band's ends, s = 0 or 1)."""
    if s == 0.0:
        return 0.0
    if s == 1.0:
        return 1.0
    return 0.5 * (1.0 - c)


@njit
def cosine_slope_1(T, T_start, T_finish):
    """d(cosine_curve)/dT in 1/K; 0 outside (T_start, T_finish)."""
    w, s = cosine_slope_arg_1(T, T_start, T_finish)
    return cosine_slope_from_1(w, s, 0.0 if s <= 0.0 or s >= 1.0 else math.sin(math.pi * s))


@njit_inline
def cosine_slope_arg_1(T, T_start, T_finish):
    """(w, s): the band's width and s = (T - T_start) / w, the slope's sine being of pi s."""
    w = T_finish - T_start
    return w, (T - T_start) / w


@njit_inline
def cosine_slope_from_1(w, s, sn):
    """:func:`cosine_slope_1` from (w, s) (:func:`cosine_slope_arg_1`) and sn = sin(pi s) (not
    read outside the open band)."""
    if s <= 0.0 or s >= 1.0:
        return 0.0
    return 0.5 * math.pi / w * sn


@njit
def update_xi_1(xi_prev, T, As, Af, Ms, Mf):
    """Hysteretic update xi <- clip(xi_prev, xi_h(T), xi_c(T)) (docs/model.md §3.2)."""
    return update_xi_curves_1(xi_prev, T, As, Af, Ms, Mf)[0]


@njit
def update_xi_curves_1(xi_prev, T, As, Af, Ms, Mf):
    """:func:`update_xi_1` with the two curves it clips by: (xi, xi_h(T), xi_c(T)) (what
    :func:`branch_slope_from_1` needs at the same T: a Newton iteration in T evaluates each
    cosine once)."""
    xh = cosine_curve_1(T, As, Af)
    xc = cosine_curve_1(T, Mf, Ms)
    return min(max(xi_prev, xh), xc), xh, xc


@njit
def branch_slope_1(T, xi_prev, As, Af, Ms, Mf):
    """dxi/dT of the branch in effect at T starting from xi_prev (0 inside the loop)."""
    return branch_slope_from_1(T, xi_prev, cosine_curve_1(T, As, Af), cosine_curve_1(T, Mf, Ms), As, Af, Ms, Mf)


@njit
def branch_slope_from_1(T, xi_prev, xh, xc, As, Af, Ms, Mf):
    """:func:`branch_slope_1` from the curves' values at T, xh = xi_h(T) and xc = xi_c(T)
    (:func:`update_xi_curves_1`)."""
    w, s = branch_slope_arg_1(T, xi_prev, xh, xc, As, Af, Ms, Mf)
    return cosine_slope_from_1(w, s, 0.0 if s <= 0.0 or s >= 1.0 else math.sin(math.pi * s))


@njit_inline
def branch_slope_arg_1(T, xi_prev, xh, xc, As, Af, Ms, Mf):
    """(w, s) of :func:`cosine_slope_arg_1` on the branch in effect at T (the heating curve
    where xh > xi_prev, else the cooling curve where xc < xi_prev); (1, 0) inside the loop,
    whose slope :func:`cosine_slope_from_1` then gives as 0."""
    if xh > xi_prev:
        return cosine_slope_arg_1(T, As, Af)
    if xc < xi_prev:
        return cosine_slope_arg_1(T, Mf, Ms)
    return 1.0, 0.0


_sig3 = ["float64(float64, float64, float64)"]
_sig6 = ["float64(float64, float64, float64, float64, float64, float64)"]
cosine_curve = nb.vectorize(_sig3, cache=True)(cosine_curve_1.py_func)
cosine_curve_slope = nb.vectorize(_sig3, cache=True)(cosine_slope_1.py_func)
_update_xi = nb.vectorize(_sig6, cache=True)(update_xi_1.py_func)


def xi_heating(T_K, kin):
    """Major heating curve xi_h(T) (As -> Af), eq. 4.45."""
    return cosine_curve(T_K, kin.As_K, kin.Af_K)


def xi_cooling(T_K, kin):
    """Major cooling curve xi_c(T) (Mf -> Ms); equals xi_h when Ms = Af and Mf = As."""
    return cosine_curve(T_K, kin.Mf_K, kin.Ms_K)


def update_xi(xi_prev, T_K, kin):
    """Hysteretic update (numpy form of :func:`update_xi_1`)."""
    return _update_xi(xi_prev, T_K, kin.As_K, kin.Af_K, kin.Ms_K, kin.Mf_K)


def xi_equilibrium(T_K, kin):
    """eq. 4.45 itself (the thesis's non-hysteretic kinetics)."""
    return xi_heating(T_K, kin)
