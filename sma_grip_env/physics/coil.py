"""SMA coil force laws (thesis eq. 3.1–3.5 and 4.46–4.48, docs/model.md §3.3).

Pure functions that broadcast over arrays (a leading batch axis works everywhere). The laws
the env runs are compiled scalar leaves (``*_1``: :func:`thesis_force_1`,
:func:`two_state_force_1`, :func:`table_force_1`); their array forms
(:func:`thesis_force_N`, :func:`two_state_force_N`) are vectorized wrappers of the same
leaves.
``delta_m`` is the coil stretch measured from the trained (austenite, alpha = alpha_i)
length; every "coil" function describes one coil of ``n`` active loops. The as-built
actuator is doubled back around the tendon mount (section 3.1.3), so each half (n = 34
loops for coil 2) sees the full stretch and the tendon force is twice the half-coil
force: :func:`doubled_back_force_N`.

Cho two-state model, written once in terms of the wire shear stress: with the pitch
angle alpha_f of eq. 3.5 the shear strain is eq. 3.4 and the axial force of one coil is

    F = pi d^3 tau / (8 D),   tau_A = G_A gamma,   tau_M = G_M (gamma - gamma_L xi_d)

(eq. 3.3). Substituting eq. 3.4 and 3.5 gives exactly the two lines of eq. 3.1, so the
austenite line is the ``gamma_L = 0`` (or ``xi_d = 0``) case of the martensite line.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit_inline, vectorize

__all__ = [
    "check_positive",
    "check_interval",
    "thesis_force_N",
    "pitch_angle_rad",
    "shear_strain_at_pitch",
    "shear_strain",
    "force_from_stress_N",
    "detwinned_fraction",
    "martensite_stress_Pa",
    "cho_austenite_force_N",
    "cho_martensite_force_N",
    "two_state_force_N",
    "doubled_back_force_N",
    "thesis_force_1",
    "two_state_force_1",
    "table_force_1",
    "table_segment_1",
    "table_segment_force_1",
]

_BISECTION_STEPS = 60  # halves [0, 1] to 2**-60 < 1e-18: below float64 resolution of xi_d


def check_interval(name, value, low=-np.inf, high=np.inf):
    """Raise ``ValueError`` naming ``name`` unless every element is finite and in [low, high]."""
    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v < low) or np.any(v > high):
        raise ValueError(f"{name} must be finite and within [{low}, {high}], got {value!r}")


def check_positive(**named_values):
    """Raise ``ValueError`` naming the first argument that is not finite and > 0."""
    for name, value in named_values.items():
        v = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def _check_geometry(d_m, D_m, n, alpha_i_rad, nu):
    check_positive(d_m=d_m, D_m=D_m, n=n)
    check_interval("alpha_i_rad", alpha_i_rad, 0.0, np.pi / 2 - 1e-9)
    check_interval("nu", nu, -0.999, 0.5)


@njit_inline
def thesis_force_1(delta, xi, k, delta_max):
    """Thesis linear force law, eq. 4.46–4.48, clamped at zero (the compiled leaf the env runs).

    F = xi F_Au - k (delta_max - delta) with F_Au = k delta_max (eq. 4.48). Returns
    (F, dF/d(delta), dF/d(xi)); all three are 0 where the law would push.
    """
    raw = xi * k * delta_max - k * (delta_max - delta)
    if raw > 0.0:
        return raw, k, k * delta_max
    return 0.0, 0.0, 0.0


@vectorize
def _thesis_force_u(delta, xi, k, delta_max):
    return thesis_force_1(delta, xi, k, delta_max)[0]


def thesis_force_N(delta_m, xi, k_N_m, delta_max_m):
    """Array form of :func:`thesis_force_1` (eq. 4.46–4.48), checked and broadcast.

    F = xi F_Au - k (delta_max - delta) with F_Au = k delta_max (eq. 4.48: 23.0886 N at
    delta_max = 90 mm, k = 256.54 N/m). **Deviation (docs/model.md §3.3):** a tendon cannot
    push, so F = max(F, 0).

    >>> round(float(thesis_force_N(0.09, 1.0, 256.54, 0.09)), 4)
    23.0886
    """
    check_interval("xi", xi, 0.0, 1.0)
    check_positive(k_N_m=k_N_m, delta_max_m=delta_max_m)
    return _thesis_force_u(np.asarray(delta_m, dtype=float), np.asarray(xi, dtype=float), float(k_N_m),
                           float(delta_max_m))


def pitch_angle_rad(delta_m, n, D_m, alpha_i_rad):
    """Pitch angle alpha_f at stretch delta, eq. 3.5 (inverse of eq. 3.9).

    alpha_f = asin(delta cos(alpha_i) / (pi n D) + sin(alpha_i)); the argument is clipped
    to [-1, 1], i.e. the coil is at most straightened out (alpha_f = 90 deg), where the
    model itself stops meaning anything.
    """
    s = np.asarray(delta_m, dtype=float) * np.cos(alpha_i_rad) / (np.pi * n * D_m) + np.sin(alpha_i_rad)
    return np.arcsin(np.clip(s, -1.0, 1.0))


def shear_strain_at_pitch(alpha_f_rad, d_m, D_m, alpha_i_rad, nu):
    """Wire shear strain as a function of the pitch angle, eq. 3.4.

    gamma = (d/D) cos^2(alpha_i) (sin alpha_f - sin alpha_i)
            / (cos^2 alpha_f (cos^2 alpha_f + sin^2 alpha_f / (1 + nu))).
    """
    a = np.asarray(alpha_f_rad, dtype=float)
    c2, s2 = np.cos(a) ** 2, np.sin(a) ** 2
    return (d_m / D_m) * np.cos(alpha_i_rad) ** 2 * (np.sin(a) - np.sin(alpha_i_rad)) / (c2 * (c2 + s2 / (1 + nu)))


def shear_strain(delta_m, d_m, D_m, n, alpha_i_rad, nu):
    """Wire shear strain at stretch delta: eq. 3.4 with alpha_f from eq. 3.5."""
    _check_geometry(d_m, D_m, n, alpha_i_rad, nu)
    return shear_strain_at_pitch(pitch_angle_rad(delta_m, n, D_m, alpha_i_rad), d_m, D_m, alpha_i_rad, nu)


def force_from_stress_N(tau_Pa, d_m, D_m):
    """Axial force of one coil carrying wire shear stress tau: F = pi d^3 tau / (8 D).

    With tau from eq. 3.3 and gamma from eq. 3.4–3.5 this is eq. 3.1 (and eq. 3.8 when
    written in the pitch angle); it is also the inverse of eq. 3.7.
    """
    return np.pi * d_m**3 * np.asarray(tau_Pa, dtype=float) / (8.0 * D_m)


def detwinned_fraction(tau_Pa, tau_s_cr_Pa, tau_f_cr_Pa):
    """Detwinned martensite fraction xi_d(tau), eq. 3.2.

    xi_d = 0 below tau_s, 1 above tau_f and 1/2 cos(pi (tau - tau_f)/(tau_s - tau_f)) + 1/2
    in between. The printed orientation is the right one: at tau = tau_s the cosine
    argument is pi (xi_d = 0), at tau = tau_f it is 0 (xi_d = 1), and xi_d rises
    monotonically, with zero slope at both ends, as tau goes from tau_s to tau_f.
    """
    tau = np.asarray(tau_Pa, dtype=float)
    x = np.clip((tau - tau_f_cr_Pa) / (tau_s_cr_Pa - tau_f_cr_Pa), 0.0, 1.0)
    return 0.5 * np.cos(np.pi * x) + 0.5


def martensite_stress_Pa(gamma, G_M_Pa, gamma_L, tau_Ms_cr_Pa, tau_Mf_cr_Pa):
    """Martensite shear stress and detwinned fraction at shear strain gamma, eq. 3.2–3.3.

    tau_M = G_M (gamma - gamma_L xi_d) and xi_d = xi_d(tau_M) (eq. 3.2) is implicit. It is
    solved for xi_d in [0, 1] by vectorised bisection on

        h(xi_d) = xi_d - detwinned_fraction(G_M (gamma - gamma_L xi_d)),

    which is strictly increasing (xi_d(tau) is non-decreasing and tau_M decreases with
    xi_d), with h(0) <= 0 <= h(1), so the root is unique and bracketed for every gamma.
    Solving the implicit relation (rather than inserting the elastic trial stress G_M gamma
    into eq. 3.2) keeps the stress inside [tau_s, tau_f] while detwinning, i.e. gives the
    detwinning plateau: strain rises from tau_s/G_M to tau_f/G_M + gamma_L while the
    stress rises only from tau_s to tau_f, monotone and continuous in gamma, followed by
    the elastic line G_M (gamma - gamma_L). Sign convention: gamma >= 0 is stretch; for
    gamma < 0 (compression, not physical for this coil) xi_d = 0 and the law is elastic.

    Returns ``(tau_M_Pa, xi_d)``, arrays of the broadcast shape.
    """
    check_positive(G_M_Pa=G_M_Pa, tau_Ms_cr_Pa=tau_Ms_cr_Pa)
    check_interval("gamma_L", gamma_L, 0.0, 1.0)
    if np.any(np.asarray(tau_Mf_cr_Pa) <= np.asarray(tau_Ms_cr_Pa)):
        raise ValueError(f"tau_Mf_cr_Pa must exceed tau_Ms_cr_Pa, got {tau_Mf_cr_Pa!r} <= {tau_Ms_cr_Pa!r}")
    gamma, G, gL, ts, tf = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                                 (gamma, G_M_Pa, gamma_L, tau_Ms_cr_Pa, tau_Mf_cr_Pa)))
    lo, hi = np.zeros(gamma.shape), np.ones(gamma.shape)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        up = mid - detwinned_fraction(G * (gamma - gL * mid), ts, tf) > 0
        hi, lo = np.where(up, mid, hi), np.where(up, lo, mid)
    # exact end values where no / full detwinning holds, so the elastic branches are exact
    none = detwinned_fraction(G * gamma, ts, tf) == 0.0
    full = detwinned_fraction(G * (gamma - gL), ts, tf) == 1.0
    xi_d = np.where(none, 0.0, np.where(full, 1.0, 0.5 * (lo + hi)))
    return G * (gamma - gL * xi_d), xi_d


def cho_austenite_force_N(delta_m, d_m, D_m, n, alpha_i_rad, G_A_Pa, nu):
    """Full-austenite force of one coil of n loops, eq. 3.1 (first line).

    F_A = G_A d^4 / (8 D^3 n) cos^3(alpha_i) / (cos^2 a (cos^2 a + sin^2 a/(1+nu))) delta,
    a = alpha_f(delta) (eq. 3.5); computed as pi d^3 G_A gamma / (8 D), which is identical.
    For small pitch angles this is the spring rate G_A d^4 / (8 D^3 n).
    """
    check_positive(G_A_Pa=G_A_Pa)
    return force_from_stress_N(G_A_Pa * shear_strain(delta_m, d_m, D_m, n, alpha_i_rad, nu), d_m, D_m)


def cho_martensite_force_N(delta_m, d_m, D_m, n, alpha_i_rad, G_M_Pa, nu, gamma_L, tau_Ms_cr_Pa, tau_Mf_cr_Pa):
    """Full-martensite force of one coil of n loops, eq. 3.1 (second line).

    F_M = G_M d^4/(8 D^3 n) (...) delta - pi d^3 G_M gamma_L xi_d / (8 D)
        = pi d^3 tau_M / (8 D),  tau_M = G_M (gamma - gamma_L xi_d),
    with xi_d solved implicitly from eq. 3.2–3.3 (:func:`martensite_stress_Pa`). Equal to
    the elastic G_M line before detwinning starts (tau < tau_Ms) and for gamma_L = 0.
    """
    gamma = shear_strain(delta_m, d_m, D_m, n, alpha_i_rad, nu)
    tau, _ = martensite_stress_Pa(gamma, G_M_Pa, gamma_L, tau_Ms_cr_Pa, tau_Mf_cr_Pa)
    return force_from_stress_N(tau, d_m, D_m)


@njit_inline
def table_force_1(delta, grid0, dgrid, table):
    """Force of a curve tabulated on the uniform grid grid0 + j dgrid, by linear
    interpolation (extrapolating the end segments); returns (F, dF/d(delta))."""
    j = int(table_segment_1(delta, grid0, dgrid, table.shape[0]))
    return table_segment_force_1(delta, grid0, dgrid, j, table[j], table[j + 1])


# table_force_1 in its two pieces around the table's reads: the lane kernel (envs.lanes) finds
# the segments of a block, reads the table, then interpolates, the two pieces' loops packed
@njit_inline
def table_segment_1(delta, grid0, dgrid, n):
    """Index j of the segment [grid0 + j dgrid, grid0 + (j + 1) dgrid] of ``n`` table values
    that interpolates at delta, as a float (an integer in [0, n - 2]): the end segments
    extrapolate, a NaN stretch takes the first (its force is NaN all the same). Clamped as a
    float, so that the integer conversion only sees a small value (every finite delta gets its
    segment, none of the conversion's out-of-range cases) and the loop over lanes packs."""
    u = (delta - grid0) / dgrid
    uc = min(max(u, -1.0), n - 1.0) if u == u else 0.0
    j = np.floor(uc)
    j = j if j > 0.0 else 0.0         # (also turns floor(-0.0) into +0.0: j is the integer's value)
    return j if j < n - 2.0 else n - 2.0


@njit_inline
def table_segment_force_1(delta, grid0, dgrid, j, t0, t1):
    """The interpolation of :func:`table_force_1` on segment j from its end values t0, t1:
    (F, dF/d(delta))."""
    slope = (t1 - t0) / dgrid
    return t0 + (delta - grid0 - j * dgrid) * slope, slope


@njit_inline
def two_state_force_1(delta, xi, k, F_M, dF_M):
    """Two-state law mixed by austenite fraction, with the linear austenite line k delta
    (docs/model.md §3.3; the compiled leaf the env runs): F = max(0, xi k delta + (1 - xi)
    F_M(delta)), F_M the martensite force and dF_M its slope at delta. Returns
    (F, dF/d(delta), dF/d(xi)); all three are 0 where the law would push.
    """
    raw = xi * k * delta + (1.0 - xi) * F_M
    if raw > 0.0:
        return raw, xi * k + (1.0 - xi) * dF_M, k * delta - F_M
    return 0.0, 0.0, 0.0


@vectorize
def _two_state_force_u(delta, xi, k, F_M):
    return two_state_force_1(delta, xi, k, F_M, 0.0)[0]


def two_state_force_N(delta_m, xi, k_N_m, F_M_N):
    """Array form of :func:`two_state_force_1`: max(0, xi k delta + (1 - xi) F_M), checked
    and broadcast (docs/model.md §3.3)."""
    check_interval("xi", xi, 0.0, 1.0)
    check_positive(k_N_m=k_N_m)
    return _two_state_force_u(np.asarray(delta_m, dtype=float), np.asarray(xi, dtype=float), float(k_N_m),
                              np.asarray(F_M_N, dtype=float))


def doubled_back_force_N(half_force_N):
    """Tendon force of the doubled-back coil: 2 x the force of one half (section 3.1.3).

    Each half (n/2 loops, 34 for coil 2) is stretched by the full tendon stretch delta.
    """
    return 2.0 * np.asarray(half_force_N, dtype=float)
