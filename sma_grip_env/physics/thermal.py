"""Lumped thermal model of the SMA wire (thesis eq. 4.37–4.44, docs/model.md §3.1).

    m c dT/dt = i^2 R(xi) - G(T) (T - T_amb) - m L_h dxi/dt

with m = rho pi d^2/4 L_w, A = pi d L_w and heat-loss conductance G = h(T) A (+ radiation).

Two steppers, both scalar numba functions of (env index, state, input, parameters):

* :func:`closed_form_1` — the exact solution for constant current, R and h and no latent
  heat (the ``thesis`` preset): T(t+dt) = T_ss + (T - T_ss) exp(-G dt / (m c)).
* :func:`enthalpy_step_1` — for latent heat, R(xi) and h(T): the trapezoidal rule on the
  wire enthalpy E = m c T + m L_h xi with the hysteretic kinetics solved implicitly. The
  discrete energy balance (Joule in = stored + convected + latent) closes to round-off.

Parameters reach the kernels as a :class:`ThermalK` of per-env arrays (index ``e``), so
a batch may carry a different, randomized wire per env. The numpy functions at the end
(:func:`conductance_W_K`, :func:`step_enthalpy`, ...) are array forms for analysis.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numpy as np

from . import kinetics as kn
from ._jit import njit, njit_inline

STEFAN_BOLTZMANN = 5.670374419e-8  # W/(m^2 K^4)
G_ACCEL = 9.81  # m/s^2, buoyancy in natural convection
class Convection(enum.IntEnum):
    """``ThermalParams.convection``: the convection law."""

    constant = 0        # h_W_m2K
    churchill_chu = 1   # natural convection from a horizontal cylinder, :func:`churchill_chu_h_1`


class Resistance(enum.IntEnum):
    """``ThermalParams.resistance``: the wire resistance law."""

    constant = 0        # R_ohm
    phase = 1           # R_M_ohm + xi (R_A_ohm - R_M_ohm)


class ThermalK(NamedTuple):
    """Thermal parameters for the kernels (one field list: :mod:`~sma_grip_env.physics.layout`
    packs, unpacks and indexes them from it); every float field is an array over parameter
    sets. Fields named as in :class:`~sma_grip_env.params.sma.ThermalParams`; the *derived*
    ones (of the thermal and coil parameters) say their formula (L_w: wire length,
    ``CoilParams.wire_length_m``; a = pi d^2 / 4, ``CoilParams.cross_section_m2``)."""

    T_amb_K: np.ndarray            # K
    heat_capacity_J_K: np.ndarray  # derived, J/K: m c = rho_kg_m3 a L_w c_J_kgK (eq. 4.42-4.43)
    latent_heat_J: np.ndarray      # derived, J: m L_h = rho_kg_m3 a L_w latent_heat_J_kg (the whole wire)
    d_m: np.ndarray                # m, wire diameter (Churchill-Chu)
    surface_area_m2: np.ndarray    # derived, m^2: A = pi d L_w (eq. 4.39)
    h_W_m2K: np.ndarray            # W/m^2K, the constant convection coefficient
    convection_scale: np.ndarray   # multiplier on the convection coefficient (either law)
    emissivity: np.ndarray         # radiation to ambient (0 = none)
    R_ohm: np.ndarray              # ohm, the constant resistance
    R_M_ohm: np.ndarray            # derived, ohm: resistivity_M_ohm_m L_w / a (all martensite)
    R_A_ohm: np.ndarray            # derived, ohm: resistivity_A_ohm_m L_w / a (all austenite)
    convection: Convection
    resistance: Resistance


class KineticsK(NamedTuple):
    """Transformation temperatures for the kernels, arrays over parameter sets (fields as in
    :class:`~sma_grip_env.params.sma.KineticsParams`; the stress shifts per newton derived)."""

    As_K: np.ndarray
    Af_K: np.ndarray
    Ms_K: np.ndarray
    Mf_K: np.ndarray
    stress_shift_M_K_per_N: np.ndarray  # derived, K/N: stress_shift_M_K_per_MPa 1e-6 tau/F (:func:`shear_stress_per_N`)
    stress_shift_A_K_per_N: np.ndarray  # derived, K/N: stress_shift_A_K_per_MPa 1e-6 tau/F


def heat_capacity_J_K(coil, th):
    """m c of the wire (eq. 4.42–4.43)."""
    return th.rho_kg_m3 * coil.cross_section_m2 * coil.wire_length_m * th.c_J_kgK


def wire_mass_kg(coil, th):
    return th.rho_kg_m3 * coil.cross_section_m2 * coil.wire_length_m


def _full(n: int, v) -> np.ndarray:
    """n copies of float(v): from a list for a few sets (np.full costs ~1 µs a call, a randomized
    reset makes 17 of them), np.full for batches."""
    return np.array([float(v)] * n) if n <= 8 else np.full(n, float(v))


def thermal_k(coil, th, n: int = 1, latent: bool = True) -> ThermalK:
    """Kernel parameters of n identical wires (``latent`` False: without the latent heat, as
    a scene without it runs)."""
    full = lambda v: _full(n, v)  # noqa: E731
    L_over_A = coil.wire_length_m / coil.cross_section_m2
    return ThermalK(T_amb_K=full(th.T_amb_K), heat_capacity_J_K=full(heat_capacity_J_K(coil, th)),
                    latent_heat_J=full(wire_mass_kg(coil, th) * th.latent_heat_J_kg if latent else 0.0),
                    d_m=full(coil.d_m),
                    surface_area_m2=full(coil.surface_area_m2), h_W_m2K=full(th.h_W_m2K),
                    convection_scale=full(th.convection_scale), emissivity=full(th.emissivity), R_ohm=full(th.R_ohm),
                    R_M_ohm=full(th.resistivity_M_ohm_m * L_over_A), R_A_ohm=full(th.resistivity_A_ohm_m * L_over_A),
                    convection=Convection[th.convection], resistance=Resistance[th.resistance])


def shear_stress_per_N(coil) -> float:
    """The coil's nominal shear stress per newton of tendon force, tau / F = 4 D / (pi d^3) in
    Pa/N (eq. 3.1 solved for tau; each half of the doubled-back coil carries F/2)."""
    return 4.0 * coil.D_m / (math.pi * coil.d_m**3)


def kinetics_k(kin, n: int = 1, coil=None) -> KineticsK:
    """Kernel parameters of n identical wires (``coil`` for the stress shift; without it, none)."""
    tau = 0.0 if coil is None else shear_stress_per_N(coil) * 1e-6
    return KineticsK(*(_full(n, v) for v in (kin.As_K, kin.Af_K, kin.Ms_K, kin.Mf_K,
                                                      kin.stress_shift_M_K_per_MPa * tau,
                                                      kin.stress_shift_A_K_per_MPa * tau)))


@njit_inline
def shifted_1(kin, e, sA, sM):
    """The transformation temperatures (As, Af, Ms, Mf) shifted by sA (heating) and sM
    (cooling), the cooling curve kept at or below the heating curve (Ms <= Af, Mf <= As)."""
    As, Af = kin.As_K[e] + sA, kin.Af_K[e] + sA
    return As, Af, min(kin.Ms_K[e] + sM, Af), min(kin.Mf_K[e] + sM, As)


def stack_k(items):
    """Stack per-env kernel tuples (each of one env) into one tuple over envs."""
    first = items[0]
    return type(first)(*[np.concatenate([getattr(it, f) for it in items]) if isinstance(getattr(first, f), np.ndarray)
                         else getattr(first, f) for f in first._fields])


def is_linear(th, latent: bool = True) -> bool:
    """True when the closed-form step is exact (constant R and h, no latent heat (or
    ``latent`` False), no radiation)."""
    return th.convection == "constant" and th.resistance == "constant" and (th.latent_heat_J_kg == 0 or not latent) \
        and th.emissivity == 0


# ------------------------------------------------------------------ scalar equations
# the film properties' power-law fits (churchill_chu_h_1), as logarithms of their products
_LN_NU_ALPHA = math.log(1.589e-5 * 2.25e-5)     # nu alpha = 1.589e-5 * 2.25e-5 r^3.55
_LN_0559_PR = math.log(0.559 * 2.25e-5 / 1.589e-5)  # 0.559 / Pr = 0.559 (2.25e-5 / 1.589e-5) r^0.05


@njit
def churchill_chu_h_1(T, T_amb, d):
    """Natural convection from a horizontal cylinder (Churchill & Chu 1975), W/m^2K.

    Nu = (0.60 + 0.387 Ra^(1/6) / (1 + (0.559/Pr)^(9/16))^(8/27))^2 with dry-air
    properties at the film temperature (power-law fits to Incropera Table A.4, 280–500 K,
    within ~2 %): nu = 1.589e-5 r^1.75 m^2/s, k = 0.0263 r^0.82 W/mK, alpha = 2.25e-5
    r^1.80 m^2/s, r = T_film / 300 K. About 50–70 W/m^2K for this wire at 50–150 K above
    ambient. The powers are taken through one logarithm of r (Pr = nu / alpha and nu alpha
    are powers of r too) and exponentials: three logarithms and three exponentials instead
    of six powers, the same law to a few ulp (the env step evaluates it twice per thermal
    sub-step; six ``pow`` calls were a fifth of the env step).
    """
    r, g = churchill_chu_logs_1(T, T_amb, d)
    lr, lg = math.log(r), math.log(g)
    a_k, a_x = churchill_chu_exps_1(lr)
    return churchill_chu_from_1(math.exp(a_k), math.exp(churchill_chu_nu_arg_1(lr, lg, math.log1p(math.exp(a_x)))), d)


# churchill_chu_h_1 in the pieces between its transcendentals (the lane kernel takes those for a
# block of wires at once, sma_grip_env.physics.vecmath): logs -> exps -> log1p -> nu_arg -> from
@njit_inline
def churchill_chu_logs_1(T, T_amb, d):
    """The arguments of :func:`churchill_chu_h_1`'s two logarithms: r = T_film / 300 K and
    g dT d^3 / T_film."""
    dT = max(T - T_amb, 1e-6)
    # below ambient (never in a step, which keeps T >= T_amb; a trial state of an adaptive
    # solver can be anywhere) the law is taken at ambient, as dT is: finite for every T
    T_film = 0.5 * (max(T, T_amb) + T_amb)
    return T_film / 300.0, G_ACCEL * dT * d ** 3 / T_film


@njit_inline
def churchill_chu_exps_1(lr):
    """The arguments of the two exponentials of ln r: k / 0.0263 = r^0.82 and X = (0.559 / Pr)^(9/16)."""
    return 0.82 * lr, (9.0 / 16.0) * (_LN_0559_PR + 0.05 * lr)


@njit_inline
def churchill_chu_nu_arg_1(lr, lg, l1x):
    """ln(Ra) / 6 - 8/27 ln(1 + X), from ln r, ln(g dT d^3 / T_film) and log1p(X)
    (Ra = g dT d^3 / (T_film nu alpha))."""
    ln_Ra = lg - (_LN_NU_ALPHA + 3.55 * lr)
    return ln_Ra / 6.0 - (8.0 / 27.0) * l1x


@njit_inline
def churchill_chu_from_1(r082, e_nu, d):
    """h = Nu k / d from r^0.82 and exp(:func:`churchill_chu_nu_arg_1`)."""
    k = 0.0263 * r082
    Nu = (0.60 + 0.387 * e_nu) ** 2
    return Nu * k / d


@njit_inline
def conductance_1(th, e, T):
    """Heat-loss conductance G(T) = (h_conv(T) + h_rad(T)) A, so that loss = G (T - T_amb);
    h_conv = convection_scale times the law's coefficient (h_W_m2K, or Churchill-Chu)."""
    return conductance_from_1(th, e, T, 0.0 if th.convection == Convection.constant else
                              churchill_chu_h_1(T, th.T_amb_K[e], th.d_m[e]))


@njit_inline
def conductance_from_1(th, e, T, h_cc):
    """:func:`conductance_1` with the Churchill-Chu coefficient at T given (``h_cc``; unused with
    constant convection)."""
    if th.convection == Convection.constant:
        h = th.convection_scale[e] * th.h_W_m2K[e]
    else:
        h = th.convection_scale[e] * h_cc
    eps = th.emissivity[e]
    if eps > 0.0:
        Ta = th.T_amb_K[e]
        h += eps * STEFAN_BOLTZMANN * (T * T + Ta * Ta) * (T + Ta)
    return h * th.surface_area_m2[e]


@njit_inline
def resistance_1(th, e, xi):
    """R: constant (Table 4.2) or mixed by phase, R_M + xi (R_A - R_M) (Dynalloy resistivities)."""
    if th.resistance == Resistance.constant:
        return th.R_ohm[e]
    return th.R_M_ohm[e] + xi * (th.R_A_ohm[e] - th.R_M_ohm[e])


@njit_inline
def closed_form_1(th, e, T, i, h):
    """Exact step of m c dT/dt = i^2 R - h A (T - T_amb) at constant i (constant R, h)."""
    G = th.convection_scale[e] * th.h_W_m2K[e] * th.surface_area_m2[e]
    T_ss = th.T_amb_K[e] + i * i * th.R_ohm[e] / G
    return T_ss + (T - T_ss) * math.exp(-G * h / th.heat_capacity_J_K[e])


@njit
def _solve_enthalpy_1(E, xi_prev, C, mL, As, Af, Ms, Mf):
    """Solve C T + mL xi(T) = E, xi(T) = clip(xi_prev, xi_h(T), xi_c(T)): f is continuous
    and strictly increasing and xi in [0, 1] brackets the root in [(E - mL)/C, E/C];
    safeguarded Newton (bisection when a step leaves the bracket)."""
    T = (E - mL * xi_prev) / C
    x, xh, xc = kn.update_xi_curves_1(xi_prev, T, As, Af, Ms, Mf)
    if mL == 0.0 or x == xi_prev:
        return T, x
    a, b, tol = enthalpy_bracket_1(E, C, mL)
    for _ in range(ENTHALPY_SOLVE_MAX_ITER):
        # x = xi(T) at this T (and the curves xh, xc there): from before the loop, or from the
        # end of the last pass
        f, a, b, stop = enthalpy_residual_1(T, x, E, C, mL, a, b, tol)
        if stop:
            break
        T = enthalpy_newton_1(T, f, C, mL, kn.branch_slope_from_1(T, xi_prev, xh, xc, As, Af, Ms, Mf), a, b)
        x, xh, xc = kn.update_xi_curves_1(xi_prev, T, As, Af, Ms, Mf)
    return T, x


ENTHALPY_SOLVE_MAX_ITER = 100


# _solve_enthalpy_1's iteration in its pieces (the lane kernel, envs.lanes, iterates them for the
# wires of a block in lock-step, each stopping where this loop stops)
@njit_inline
def enthalpy_bracket_1(E, C, mL):
    """The root's bracket [(E - mL) / C, E / C] and the residual's tolerance: (a, b, tol)."""
    return (E - mL) / C, E / C, 1e-13 * abs(E)


@njit_inline
def enthalpy_residual_1(T, x, E, C, mL, a, b, tol):
    """The residual f = C T + mL x - E at T (x = xi(T)), the bracket narrowed by its sign and
    whether the solve stops at T: (f, a, b, stop)."""
    f = C * T + mL * x - E
    if abs(f) <= tol:
        return f, a, b, True
    if f < 0.0:
        a = T
    else:
        b = T
    return f, a, b, b - a < 1e-12


@njit_inline
def enthalpy_newton_1(T, f, C, mL, slope, a, b):
    """The next T: the Newton step with xi's branch slope at T, bisecting when it leaves (a, b)."""
    Tn = T - f / (C + mL * slope)
    if not (a < Tn < b):
        Tn = 0.5 * (a + b)
    return Tn


@njit_inline
def _enthalpy_trapezoid_1(kin, e, T, xi, h, mc, mL, Ta, P, G, sA, sM):
    E, C, As, Af, Ms, Mf = _trapezoid_args_1(kin, e, T, xi, h, mc, mL, Ta, P, G, sA, sM)
    return _solve_enthalpy_1(E, xi, C, mL, As, Af, Ms, Mf)


@njit_inline
def _trapezoid_args_1(kin, e, T, xi, h, mc, mL, Ta, P, G, sA, sM):
    C = mc + 0.5 * h * G
    E = mc * T + mL * xi + h * P - 0.5 * h * G * (T - Ta) + 0.5 * h * G * Ta
    As, Af, Ms, Mf = shifted_1(kin, e, sA, sM)
    return E, C, As, Af, Ms, Mf


@njit_inline
def enthalpy_trapezoid_args_1(th, kin, e, T, xi, h, sA, sM, P, G):
    """The arguments (E, C, As, Af, Ms, Mf) of the solve of :func:`enthalpy_predictor_1` (and
    of :func:`enthalpy_corrector_1`'s, with its P and G): the trapezoid's solve is
    ``_solve_enthalpy_1(E, xi, C, latent_heat, As, Af, Ms, Mf)``."""
    return _trapezoid_args_1(kin, e, T, xi, h, th.heat_capacity_J_K[e], th.latent_heat_J[e], th.T_amb_K[e], P, G,
                             sA, sM)


@njit
def _enthalpy_once_1(th, kin, e, T, xi, i, h, sA, sM):
    """One trapezoidal enthalpy step of length h (see :func:`enthalpy_step_1`); also returns
    the largest conductance G it used (the predictor's, at T, or the corrector's)."""
    G = conductance_1(th, e, T)
    P = i * i * resistance_1(th, e, xi)
    if not varying_1(th, e):
        return enthalpy_corrector_1(th, kin, e, T, xi, h, sA, sM, P, G, G)
    Tp, xp = enthalpy_predictor_1(th, kin, e, T, xi, h, sA, sM, P, G)
    return enthalpy_corrector_1(th, kin, e, T, xi, h, sA, sM, i * i * resistance_1(th, e, 0.5 * (xi + xp)),
                                conductance_1(th, e, 0.5 * (T + Tp)), G)


@njit_inline
def varying_1(th, e):
    """Whether R or G vary (then :func:`_enthalpy_once_1` takes them at the step's midpoint)."""
    return th.resistance != Resistance.constant or th.convection != Convection.constant or th.emissivity[e] > 0.0


@njit_inline
def enthalpy_predictor_1(th, kin, e, T, xi, h, sA, sM, P, G):
    """The predictor of :func:`_enthalpy_once_1`: the trapezoid with P and G at its start."""
    return _enthalpy_trapezoid_1(kin, e, T, xi, h, th.heat_capacity_J_K[e], th.latent_heat_J[e], th.T_amb_K[e], P,
                                 G, sA, sM)


@njit_inline
def enthalpy_corrector_1(th, kin, e, T, xi, h, sA, sM, P, G, G0):
    """The step of :func:`_enthalpy_once_1` with P and G (at the midpoint, or the start when they
    are constant; ``G0`` the conductance at the start): (T, xi, joule, convected, latent, max G)."""
    mL, Ta = th.latent_heat_J[e], th.T_amb_K[e]
    T1, xi1 = _enthalpy_trapezoid_1(kin, e, T, xi, h, th.heat_capacity_J_K[e], mL, Ta, P, G, sA, sM)
    return enthalpy_corrector_from_1(th, e, T, xi, h, P, G, G0, T1, xi1)


@njit_inline
def enthalpy_corrector_from_1(th, e, T, xi, h, P, G, G0, T1, xi1):
    """:func:`enthalpy_corrector_1` from its solve's (T1, xi1)."""
    mL, Ta = th.latent_heat_J[e], th.T_amb_K[e]
    return T1, xi1, h * P, 0.5 * h * G * ((T - Ta) + (T1 - Ta)), mL * (xi1 - xi), max(G0, G)


@njit_inline
def enthalpy_step_1(th, kin, e, T, xi, i, h, sA=0.0, sM=0.0):
    """Trapezoidal step of the enthalpy balance with hysteretic kinetics.

    E_{n+1} - E_n = h [P - G (T_n + T_{n+1} - 2 T_amb) / 2],  E = m c T + m L_h xi,

    with P = i^2 R(xi) and G = G(T) taken at the step's midpoint (predictor: the same step
    with R and G at its start) whenever R or G vary, so the step is second order in R(xi)
    and h(T) too. ``sA`` / ``sM`` (K) move As, Af / Ms, Mf (the stress shift of
    docs/model.md §3.2, frozen over the step). Returns (T, xi, joule_J, convected_J,
    latent_J); the discrete balance joule = stored + convected + latent closes to round-off.

    Positivity (docs/model.md §5.2): the trapezoid multiplies T - T_amb by
    (m c - h G/2) / (m c + h G/2), which is negative once h G > 2 m c; then T overshoots its
    steady state and can land below ambient (at a huge current the predictor's temperature,
    and with radiation G ~ T^3, make G huge). Such a step is split into halves, recursively,
    until every piece has h G <= 2 m c (G of its predictor and of its corrector): each accepted piece keeps T >= T_amb while heating
    from T >= T_amb. Nominal runs never split (h G / m c ~ 1e-4).
    """
    T1, xi1, J, C, L, G = _enthalpy_once_1(th, kin, e, T, xi, i, h, sA, sM)
    if 0.5 * h * G <= th.heat_capacity_J_K[e]:
        return T1, xi1, J, C, L
    # split: pieces of h / 2^k, grown back after each accepted piece
    Jt = 0.0
    Ct = 0.0
    Lt = 0.0
    left = h
    hp = 0.5 * h
    while left > 1e-12 * h:
        hp = min(hp, left)
        T1, xi1, J, C, L, G = _enthalpy_once_1(th, kin, e, T, xi, i, hp, sA, sM)
        if 0.5 * hp * G > th.heat_capacity_J_K[e] and hp > 1e-9 * h:
            hp *= 0.5
            continue
        Jt += J
        Ct += C
        Lt += L
        T = T1
        xi = xi1
        left -= hp
        hp *= 2.0
    return T, xi, Jt, Ct, Lt


# ------------------------------------------------------------------ array forms (analysis, tests)
@njit_inline
def substep_1(th, kin, e, T, xi, i, h, sA, sM, linear):
    """One thermal sub-step at constant current i, the kinetics with it: the exact closed
    form (``linear``: R, h constant and no latent heat; xi by the hysteretic update at the
    new T) or :func:`enthalpy_step_1`. ``sA`` / ``sM`` (K) shift As, Af / Ms, Mf (the stress
    shift of docs/model.md §3.2, frozen over the sub-step). Returns (T, xi, joule_J,
    convected_J, latent_J); on the closed-form path joule = i^2 R h and the convected and
    latent terms are 0 (not accounted there)."""
    if linear:
        T1 = closed_form_1(th, e, T, i, h)
        As, Af, Ms, Mf = shifted_1(kin, e, sA, sM)
        return T1, kn.update_xi_1(xi, T1, As, Af, Ms, Mf), i * i * th.R_ohm[e] * h, 0.0, 0.0
    return enthalpy_step_1(th, kin, e, T, xi, i, h, sA, sM)


@njit_inline
def substeps_1(th, kin, e, T, xi, i, h, n_sub, sA, sM, linear):
    """``n_sub`` thermal sub-steps of :func:`substep_1` (the thermal half of one control step
    of the kernel, with the stress shift held over the step); returns (T, xi, joule_J,
    convected_J, latent_J), the energy terms summed over the sub-steps."""
    J = 0.0
    C = 0.0
    L = 0.0
    for _ in range(n_sub):
        T, xi, dJ, dC, dL = substep_1(th, kin, e, T, xi, i, h, sA, sM, linear)
        J += dJ
        C += dC
        L += dL
    return T, xi, J, C, L


@njit
def _map_T(th, out, T, which, xi):
    for e in range(T.shape[0]):
        if which == 0:
            out[e] = conductance_1(th, e, T[e])
        elif which == 1:
            out[e] = resistance_1(th, e, xi[e])
        else:
            out[e] = churchill_chu_h_1(T[e], th.T_amb_K[e], th.d_m[e])
    return out


def _broadcast_call(coil, th, T, xi, which):
    T = np.asarray(T, dtype=float)
    xi = np.asarray(xi, dtype=float)
    shape = np.broadcast_shapes(T.shape, xi.shape)
    Tf = np.broadcast_to(T, shape).ravel().copy()
    xf = np.broadcast_to(xi, shape).ravel().copy()
    n = max(Tf.size, 1)
    k = thermal_k(coil, th, n)
    return _map_T(k, np.empty(Tf.size), Tf, which, xf).reshape(shape)


def conductance_W_K(T_K, coil, th):
    """G(T) in W/K for any array of temperatures."""
    return _broadcast_call(coil, th, T_K, 0.0, 0)


def resistance_ohm(xi, coil, th):
    """R(xi) in ohm for any array of austenite fractions."""
    return _broadcast_call(coil, th, 0.0, xi, 1)


def churchill_chu_h_W_m2K(T_K, T_amb_K, d_m):
    """Churchill–Chu coefficient for any array of temperatures (see :func:`churchill_chu_h_1`)."""
    T = np.asarray(T_K, dtype=float)
    return np.vectorize(churchill_chu_h_1.py_func)(T, T_amb_K, d_m) if T.ndim else churchill_chu_h_1(float(T), T_amb_K, d_m)


@njit
def _closed_form_many(th, T, i, h):
    out = np.empty(T.shape[0])
    for e in range(T.shape[0]):
        out[e] = closed_form_1(th, 0, T[e], i[e], h)
    return out


def step_closed_form(T_K, current_A, dt_s, coil, th):
    """Exact closed-form step: the array form of :func:`closed_form_1` (broadcast over T
    and the current)."""
    T, i = np.broadcast_arrays(np.asarray(T_K, dtype=float), np.asarray(current_A, dtype=float))
    out = _closed_form_many(thermal_k(coil, th), np.ascontiguousarray(T.ravel()), np.ascontiguousarray(i.ravel()),
                            float(dt_s))
    return out.reshape(T.shape)


def step_enthalpy(T_K, xi, current_A, dt_s, coil, th, kin):
    """Array form of :func:`enthalpy_step_1`; returns (T, xi, energy-terms dict in J)."""
    T, xi, i = np.broadcast_arrays(np.asarray(T_K, float), np.asarray(xi, float), np.asarray(current_A, float))
    shape = T.shape
    T, xi, i = (a.ravel().copy() for a in (T, xi, i))
    n = T.size
    out = _enthalpy_many(thermal_k(coil, th, n), kinetics_k(kin, n), T, xi, i, float(dt_s))
    T1, xi1, joule, conv, latent = (o.reshape(shape) for o in out)
    return T1, xi1, {"joule": joule, "convected": conv, "stored_sensible": heat_capacity_J_K(coil, th) * (T1 - T_K),
                     "latent": latent}


@njit
def _enthalpy_many(th, kin, T, xi, i, h):
    n = T.shape[0]
    out = np.empty((5, n))
    for e in range(n):
        r = enthalpy_step_1(th, kin, e, T[e], xi[e], i[e], h)
        for j in range(5):
            out[j, e] = r[j]
    return out[0], out[1], out[2], out[3], out[4]
