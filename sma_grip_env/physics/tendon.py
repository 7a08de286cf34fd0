"""The actuator's force law: the SMA coil in series with the tendon (docs/model.md §2.4, §3.3).

The coil law of the preset (:mod:`sma_grip_env.physics.coil`'s compiled leaves: the
thesis law, eq. 4.46–4.48, or the two-state law with the tabulated martensite curve) at a
coil stretch delta is :func:`tendon_force_1`; :func:`tendon_1` solves the series tendon
compliance for the force at a tendon excursion. :class:`ForceK` is the law's compiled
parameter bundle (:func:`force_k`); :func:`tendon` and :func:`tendon_force` are the
array forms.
"""

from __future__ import annotations

import enum
import math
from typing import Annotated, NamedTuple

import numpy as np

from . import coil
from ._jit import njit, njit_inline
from .layout import TAIL


class ForceLaw(enum.IntEnum):
    """``ForceParams.model``: the coil force law."""

    thesis = 0       # eq. 4.46-4.48
    two_state = 1    # austenite line + tabulated Cho martensite curve


class ForceK(NamedTuple):
    """Coil force law for the kernels (the one field list of the force block,
    :mod:`~sma_grip_env.physics.layout`; the table is the layout's variable-length tail)."""

    model: ForceLaw
    delta0_m: float               # mounting stretch (coil + tendon) with the finger straight
    k_N_m: float                  # austenite stiffness
    delta_max_m: float            # deflection at which F_Au = k delta_max is measured (eq. 4.47)
    table_start_m: float          # derived: first coil stretch of the martensite table (0)
    table_step_m: float           # derived: the table's spacing
    table_N: Annotated[np.ndarray, TAIL]  # derived: tendon force of the martensite coil on the grid
    tendon_compliance_m_N: float  # series compliance of the tendon path, 1 / k_t (0 = rigid)

    @property
    def c_t(self) -> float:
        """``tendon_compliance_m_N`` under its former name (agents/calibrate.py still reads it)."""
        return self.tendon_compliance_m_N


MARTENSITE_TABLE_MAX_M = 0.2  # tabulate F_M(delta) on [0, 200 mm]


def force_k(force, coil_params) -> ForceK:
    """The compiled force law of a preset's ForceParams and CoilParams (pure; the Cho
    martensite curve of the doubled-back coil tabulated on [0, 200 mm] for ``two_state``)."""
    fo, c = force, coil_params
    grid = np.linspace(0.0, MARTENSITE_TABLE_MAX_M, 2001)
    if fo.model == "two_state":
        half = coil.cho_martensite_force_N(
            grid, d_m=c.d_m, D_m=c.D_m, n=c.n_half, alpha_i_rad=c.alpha_i_rad, G_M_Pa=fo.G_M_Pa,
            nu=fo.nu, gamma_L=fo.gamma_L, tau_Ms_cr_Pa=fo.tau_Ms_cr_Pa, tau_Mf_cr_Pa=fo.tau_Mf_cr_Pa)
        table = np.asarray(coil.doubled_back_force_N(half), dtype=float)
    else:
        table = np.zeros_like(grid)
    return ForceK(model=ForceLaw[fo.model], delta0_m=fo.delta0_m, k_N_m=fo.k_N_m, delta_max_m=fo.delta_max_m,
                  table_start_m=0.0, table_step_m=float(grid[1] - grid[0]), table_N=table,
                  tendon_compliance_m_N=fo.tendon_compliance_m_N)


@njit_inline
def tendon_force_1(delta, xi, fo):
    """Tendon force F(delta, xi) >= 0 with dF/d(delta) and dF/d(xi): the preset's coil law
    (docs/model.md §3.3), all three 0 where the law is clamped.

    thesis: :func:`coil.thesis_force_1` (eq. 4.47); two_state: :func:`coil.two_state_force_1`
    with the doubled-back Cho martensite curve F_M tabulated (:func:`coil.table_force_1`).
    """
    if fo.model == ForceLaw.thesis:
        return coil.thesis_force_1(delta, xi, fo.k_N_m, fo.delta_max_m)
    Fm, slope = coil.table_force_1(delta, fo.table_start_m, fo.table_step_m, fo.table_N)
    return coil.two_state_force_1(delta, xi, fo.k_N_m, Fm, slope)


@njit_inline
def tendon_force_segment_1(delta, xi, fo, j, t0, t1):
    """:func:`tendon_force_1` with the martensite table's segment j at delta and its end values
    t0, t1 given (:func:`coil.table_segment_1`; ignored by the thesis law): the law's
    arithmetic without the table's reads, for a loop over lanes (envs.lanes)."""
    if fo.model == ForceLaw.thesis:
        return coil.thesis_force_1(delta, xi, fo.k_N_m, fo.delta_max_m)
    Fm, slope = coil.table_segment_force_1(delta, fo.table_start_m, fo.table_step_m, j, t0, t1)
    return coil.two_state_force_1(delta, xi, fo.k_N_m, Fm, slope)


TENDON_SOLVE_MAX_ITER = 100


@njit_inline
def tendon_1(excursion, xi, fo):
    """Tendon force, coil stretch and their sensitivities for a tendon excursion (docs/model.md §2.4).

    The coil and the tendon path are springs in series between the stage and the tip: the
    coil stretch is delta = delta0 - Delta - F / k_t, with F = F_coil(delta, xi) of
    :func:`tendon_force_1`. For a rigid tendon (c_t = 1 / k_t = 0) delta = delta0 - Delta
    directly; otherwise delta solves delta + c_t F_coil(delta, xi) = delta0 - Delta, whose
    left side increases strictly (F_coil rises with delta). F_coil is piecewise linear in
    delta (the linear austenite line, the tabulated martensite curve, the clamp), so Newton
    safeguarded by the bracket [u - c_t F_coil(u), u] (u = delta0 - Delta) ends exactly on
    the root's segment within a few iterations (a step that would leave the bracket, or land
    on its end, bisects instead: the bracket halves at least every other iteration).

    Returns (F, dF/d(excursion), dF/d(xi), delta). With the series stiffness
    k_s = dF_coil/d delta: dF/d(excursion) = -k_s / (1 + c_t k_s), dF/dxi = (dF_coil/dxi)
    / (1 + c_t k_s).
    """
    u = fo.delta0_m - excursion
    if fo.tendon_compliance_m_N == 0.0:
        F, d_delta, d_xi = tendon_force_1(u, xi, fo)
        return F, -d_delta, d_xi, u
    c = fo.tendon_compliance_m_N
    F, kd, kx = tendon_force_1(u, xi, fo)
    if F <= 0.0:
        return 0.0, 0.0, 0.0, u
    lo, hi, d, tol = tendon_bracket_1(u, c, F, kd)
    exact = False
    for _ in range(TENDON_SOLVE_MAX_ITER):
        d, lo, hi, F, kd, kx, exact, stop = tendon_iterate_1(d, lo, hi, u, c, tol, xi, fo)
        if stop:
            break
    if not exact:
        F, kd, kx = tendon_force_1(d, xi, fo)
    return tendon_result_1(F, kd, kx, d, c)


# tendon_1's solve in pieces: the lane kernel (sma_grip_env.envs.lanes) iterates them for a block
# of envs in lock-step, each env stopping where this loop stops
@njit_inline
def tendon_bracket_1(u, c, F, kd):
    """The solve's start from the slack end u (F, kd the coil's force and slope there): the
    bracket [u - c F, u], the first Newton point and the tolerance: (lo, hi, d, tol)."""
    return u - c * F, u, u - c * F / (1.0 + c * kd), 1e-15 * (1.0 + abs(u))


@njit_inline
def tendon_iterate_1(d, lo, hi, u, c, tol, xi, fo):
    """One iteration of the safeguarded Newton solve of :func:`tendon_1`: returns (d, lo, hi, F,
    kd, kx, exact, stop) — the next point (the same d when exact), the bracket, the law at the
    point it evaluated, whether that point is the root exactly and whether the solve stops."""
    d = tendon_point_1(d, lo, hi)
    F, kd, kx = tendon_force_1(d, xi, fo)
    d, lo, hi, exact, stop = tendon_advance_1(d, lo, hi, u, c, tol, F, kd)
    return d, lo, hi, F, kd, kx, exact, stop


# tendon_iterate_1 in its pieces around the law's evaluation (the lane kernel evaluates the law
# of a block between them)
@njit_inline
def tendon_point_1(d, lo, hi):
    """The point an iteration evaluates: the Newton point d when strictly inside the bracket,
    else its midpoint (a Newton step onto an end of the bracket can cycle between the ends)."""
    return d if lo < d < hi else 0.5 * (lo + hi)


@njit_inline
def tendon_advance_1(d, lo, hi, u, c, tol, F, kd):
    """The rest of the iteration from the law (F, its slope kd) at the point d: (the next
    point — d itself when d is the root exactly —, lo, hi, exact, stop)."""
    phi = d + c * F - u
    if phi == 0.0:                     # F, kd, kx are the law's at this d already
        return d, lo, hi, True, True   # (~3/4 of the solves along an episode end here)
    if phi > 0.0:
        hi = d
    else:
        lo = d
    step = phi / (1.0 + c * kd)
    return d - step, lo, hi, False, abs(step) <= tol or hi - lo <= tol


@njit_inline
def tendon_result_1(F, kd, kx, d, c):
    """(F, dF/d(excursion), dF/d(xi), delta) of :func:`tendon_1` from the law at the solution d."""
    den = 1.0 + c * kd
    return F, -kd / den, kx / den, d


@njit
def tendon_force_of_excursion_1(excursion, xi, fo):
    """(F, dF/d(excursion)) of :func:`tendon_1` (for the equilibrium solver)."""
    F, dF_dexc, _, _ = tendon_1(excursion, xi, fo)
    return F, dF_dexc


@njit
def _many(x, xi, fo, at_stretch):
    """Per element: (F, dF/d(delta)) of :func:`tendon_force_1` at coil stretches x
    (``at_stretch``), else (F, delta) of :func:`tendon_1` at tendon excursions x."""
    n = x.shape[0]
    F = np.empty(n)
    b = np.empty(n)
    for e in range(n):
        if at_stretch:
            F[e], b[e], _ = tendon_force_1(x[e], xi[e], fo)
        else:
            F[e], _, _, b[e] = tendon_1(x[e], xi[e], fo)
    return F, b


def _array_form(x, xi, fo, at_stretch):
    x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(xi, float))
    F, b = _many(np.ascontiguousarray(x.ravel()), np.ascontiguousarray(z.ravel()), fo, at_stretch)
    return F.reshape(x.shape), b.reshape(x.shape)


def tendon(excursion_m, xi, fo: ForceK):
    """Array form of :func:`tendon_1`: (F, coil stretch delta) for tendon excursions."""
    return _array_form(excursion_m, xi, fo, False)


def tendon_force(delta_m, xi, fo: ForceK):
    """Array form of :func:`tendon_force_1` (the coil's law at a given coil stretch):
    (F, dF/d(delta))."""
    return _array_form(delta_m, xi, fo, True)
