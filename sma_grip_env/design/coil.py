"""Cho static two-state SMA coil design method (thesis section 3.1.2, eq. 3.6–3.12).

Given the forces required at the two ends of the stroke (full austenite F_A at the short
end, full martensite F_M at the long end), the stroke, the wire and coil diameters and
the initial pitch angle, find the pitch angles of the two end points (eq. 3.8), the loop
count (eq. 3.11) and the trained length (eq. 3.12).

Worked example (section 3.1.3, docs/model.md §4.2): Table 3.1 (d = 381 um), D = 1.961 mm,
alpha_i = 0.1 deg, F_A = 7.5 N, F_M = 2.5 N per half (xi = 1), 37 mm stroke gives
alpha_Af = 10.64 deg, alpha_Mf = 21.04 deg, n = 34.41 -> 34, l_i = 13.48 mm (unrounded
n) / 13.32 mm (n = 34); the thesis prints 10.7 deg, 21.1 deg, 34, 13.5 mm (eq. 3.15–3.16).
Eq. 3.16 prints cos(10.7 deg) in the numerator where eq. 3.11 has cos(alpha_i): a typo
(with it n = 33.85, which happens to round to 34 as well); eq. 3.11 is used here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..params.base import check_array
from ..params.limits import COIL_DESIGN
from ..physics.coil import check_interval, check_positive, force_from_stress_N, shear_strain_at_pitch

__all__ = ["CoilDesign", "design_coil", "required_force_and_stress", "coil_diameter_for_force_m"]

_ALPHA_MAX_RAD = np.pi / 2 - 1e-9  # upper bracket: F -> infinity as alpha -> 90 deg


@dataclass(frozen=True)
class CoilDesign:
    """Result of :func:`design_coil` (floats, or arrays of the broadcast input shape)."""

    alpha_Af_rad: float  # pitch angle at the austenite end point (eq. 3.8)
    alpha_Mf_rad: float  # pitch angle at the martensite end point (eq. 3.8)
    n_loops: float  # eq. 3.11, unrounded
    n_loops_rounded: int  # nearest whole number of loops (>= 1)
    trained_length_m: float  # eq. 3.12 with n_loops_rounded
    trained_length_unrounded_m: float  # eq. 3.12 with n_loops


def required_force_and_stress(F_A_N, F_M_N, tau_A_cr_Pa=183e6, tau_M_cr_Pa=114e6):
    """(F_r, tau_r): the end point with the larger force/critical-stress ratio, eq. 3.6.

    Defaults: Table 3.1 tau_A^cr = 183 MPa and tau_Mf^cr = 114 MPa (as used in eq. 3.13).
    Scalar inputs only; returns a tuple of floats.
    """
    check_positive(F_A_N=F_A_N, tau_A_cr_Pa=tau_A_cr_Pa, tau_M_cr_Pa=tau_M_cr_Pa)
    check_interval("F_M_N", F_M_N, 0.0)
    if F_A_N / tau_A_cr_Pa >= F_M_N / tau_M_cr_Pa:
        return float(F_A_N), float(tau_A_cr_Pa)
    return float(F_M_N), float(tau_M_cr_Pa)


def coil_diameter_for_force_m(F_r_N, tau_r_Pa, d_m):
    """Coil diameter from the conventional spring relation, eq. 3.7: D = tau_r pi d^3 / (8 F_r).

    It is the coil that reaches wire stress tau_r at force F_r (inverse of F = pi d^3 tau/(8D)).
    """
    check_positive(F_r_N=F_r_N, tau_r_Pa=tau_r_Pa, d_m=d_m)
    return np.pi * np.asarray(tau_r_Pa, dtype=float) * np.asarray(d_m, dtype=float) ** 3 / (8.0 * np.asarray(F_r_N, dtype=float))


def _pitch_for_force(F_N, G_Pa, offset_stress_Pa, d_m, D_m, alpha_i_rad, nu, name):
    """Solve eq. 3.8, F = pi d^3 (G gamma(alpha) - offset) / (8 D), for alpha in (alpha_i, 90 deg).

    The right side increases strictly with alpha (from -pi d^3 offset/(8D) at alpha_i to
    infinity), so a root exists iff F exceeds its value at alpha_i.
    """
    def residual(a):
        return float(force_from_stress_N(G_Pa * shear_strain_at_pitch(a, d_m, D_m, alpha_i_rad, nu)
                                         - offset_stress_Pa, d_m, D_m)) - F_N

    if residual(alpha_i_rad) >= 0:
        raise ValueError(f"{name}={F_N!r} is not above the coil force at alpha_i: eq. 3.8 has no root")
    return brentq(residual, alpha_i_rad, _ALPHA_MAX_RAD, xtol=1e-15, rtol=4 * np.finfo(float).eps)


def _design_one(F_A_N, F_M_N, stroke_m, d_m, D_m, alpha_i_rad, G_A_Pa, G_M_Pa, nu, gamma_L, xi_detwinned):
    if F_M_N >= F_A_N:
        raise ValueError(f"F_M_N={F_M_N!r} must be below F_A_N={F_A_N!r}: the martensite (long) end of "
                         "the stroke needs the smaller force")
    a_A = _pitch_for_force(F_A_N, G_A_Pa, 0.0, d_m, D_m, alpha_i_rad, nu, "F_A_N")
    a_M = _pitch_for_force(F_M_N, G_M_Pa, G_M_Pa * gamma_L * xi_detwinned, d_m, D_m, alpha_i_rad, nu, "F_M_N")
    if a_M <= a_A:
        raise ValueError(f"alpha_Mf ({np.degrees(a_M):.4g} deg) <= alpha_Af ({np.degrees(a_A):.4g} deg): "
                         "no positive stroke with these forces and moduli (G_M_Pa, G_A_Pa)")
    n = np.cos(alpha_i_rad) * stroke_m / (np.pi * D_m * (np.sin(a_M) - np.sin(a_A)))  # eq. 3.11
    n_round = int(np.floor(n + 0.5))
    if n_round < 1:
        raise ValueError(f"stroke_m={stroke_m!r} needs n = {n:.3g} < 0.5 loops")
    per_loop_m = np.pi * D_m * np.tan(alpha_i_rad) + d_m  # eq. 3.12
    return a_A, a_M, n, n_round, n_round * per_loop_m, n * per_loop_m


def design_coil(F_A_N, F_M_N, stroke_m, d_m, D_m, alpha_i_rad, G_A_Pa=18.26e9, G_M_Pa=6.98e9, nu=0.33,
                gamma_L=0.05, xi_detwinned=1.0):
    """Cho coil design, eq. 3.8 (pitch angles, scipy brentq), 3.11 (loops), 3.12 (length).

    eq. 3.8:  F_A = pi d^3 G_A gamma(alpha_Af) / (8 D),
              F_M = pi d^3 G_M (gamma(alpha_Mf) - gamma_L xi) / (8 D),
              gamma(alpha) of eq. 3.4; xi = ``xi_detwinned`` (thesis: fully detwinned, 1).
    eq. 3.11: n = cos(alpha_i) stroke / (pi D (sin alpha_Mf - sin alpha_Af)).
    eq. 3.12: l_i = n (pi D tan(alpha_i) + d).

    Material defaults are Table 3.1. Inputs broadcast (one brentq solve per element);
    the result holds floats for scalar inputs, arrays otherwise.

    Raises ``ValueError`` for non-physical input (naming the argument), F_M >= F_A, no root
    of eq. 3.8, or a stroke too short for one loop.
    """
    check_positive(F_A_N=F_A_N, stroke_m=stroke_m, d_m=d_m, D_m=D_m, G_A_Pa=G_A_Pa, G_M_Pa=G_M_Pa)
    check_interval("F_M_N", F_M_N, 0.0)
    check_interval("alpha_i_rad", alpha_i_rad, 0.0, np.pi / 2 - 1e-6)
    check_interval("nu", nu, -0.999, 0.5)
    check_interval("gamma_L", gamma_L, 0.0, 1.0)
    check_interval("xi_detwinned", xi_detwinned, 0.0, 1.0)
    for name, value in (("F_A_N", F_A_N), ("F_M_N", F_M_N), ("stroke_m", stroke_m), ("d_m", d_m), ("D_m", D_m)):
        check_array(name, value, COIL_DESIGN[name])
    if np.any(np.asarray(D_m) <= np.asarray(d_m)):
        raise ValueError(f"D_m={D_m!r} must exceed the wire diameter d_m={d_m!r}")
    args = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                 (F_A_N, F_M_N, stroke_m, d_m, D_m, alpha_i_rad, G_A_Pa, G_M_Pa, nu, gamma_L,
                                  xi_detwinned)))
    shape = args[0].shape
    rows = [_design_one(*(float(a[idx]) for a in args)) for idx in np.ndindex(shape)]
    cols = [np.array(c).reshape(shape) for c in zip(*rows)]
    if shape == ():
        cols = [c.item() for c in cols]
    return CoilDesign(*cols)
