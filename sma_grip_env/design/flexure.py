"""Flexure design algorithm of the compliant finger (thesis section 2.3, eq. 2.49, 5.1, 5.3).

For an actuator (tendon) force F, design joint angles theta_i, link height H, flexure
width w, routing-hole height H_r, modulus E and a flexure length offset, iterate to a
fixed point (section 2.3, steps 2–7):

    M      = F (H_r - t_ref/2)                      step 3, tip moment
    L_f,i  = (H - t_i) theta_i + offset             step 4, eq. 5.1
    tau_i  = M                                      step 5, tau = J^T (0, 0, M)
    t_i    = cbrt(12 L_f,i tau_i / (E w theta_i))   step 6, eq. 2.49

(the last row of the planar 3R Jacobian is (1, 1, 1), so a pure tip moment loads every
joint with M).

Which thickness sets the moment arm (``moment_arm``): the thesis writes a single t_o.
With ``"distal"`` (default) t_ref = t_3, the arm of the tip-anchored tendon about the
distal flexure; this reproduces Table 5.1 to ~1e-6 mm in t. Using each joint's own
thickness (``"per_joint"``, r_i = H_r - t_i/2 as in eq. 4.50) misses Table 5.1 t_2 by
2.6e-4 mm. (In Table 5.1 t_3 is also the largest thickness, so "distal" and "thickest"
cannot be told apart from the data.) With offset 0 all t_i are equal and independent of
theta, so both variants give the same Table 2.1 design.

Design angles: theta = (86.66, 106.68, 76.66) deg (docs/model.md §4.1), rounded to 0.01 deg.
That rounding limits the agreement with the tables: L_f is off by up to 1e-3 mm (Table
2.1 L_f,1 and L_f,2 miss the last printed digit by one unit) and 3e-4 mm (Table 5.1).
Inverting eq. 5.1 on the six-digit Table 5.1 values, theta_i = (L_f,i - 0.5 mm)/(H - t_i),
gives :data:`TABLE_5_1_ANGLES_DEG` (sum 269.99999 deg); with these unrounded angles the
algorithm reproduces Table 2.1 to every printed digit and Table 5.1 to ~1e-6 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics.coil import check_interval, check_positive

__all__ = ["FlexureDesign", "design_flexures", "flexure_stress_Pa", "PRINTED_ANGLES_DEG", "TABLE_5_1_ANGLES_DEG"]

#: Design joint angles of docs/model.md §4.1 (inverse kinematics of Q = (15, 6) mm, 270 deg).
PRINTED_ANGLES_DEG = (86.66, 106.68, 76.66)
#: The same angles unrounded, recovered from thesis Table 5.1 by inverting eq. 5.1
#: (t = 2.088747, 2.084393, 2.091766 mm; L_f = 13.978551, 17.100158, 12.418647 mm; H = 11 mm).
TABLE_5_1_ANGLES_DEG = (86.661672, 106.680229, 76.658086)

_MOMENT_ARMS = ("distal", "per_joint")


@dataclass(frozen=True)
class FlexureDesign:
    """Converged flexure design. Elements are floats, or arrays of the batch shape."""

    t_m: tuple  # flexure thicknesses (t_1, t_2, t_3)
    Lf_m: tuple  # flexure lengths (L_f,1, L_f,2, L_f,3), eq. 5.1
    iterations: int  # fixed-point iterations used (the maximum over a batch)


def _split(a):
    """Last axis (joints) of ``a`` as a tuple of floats (scalar design) or arrays (batch)."""
    return tuple(x.item() if x.ndim == 0 else x for x in np.moveaxis(a, -1, 0))


def design_flexures(force_N, H_m, w_m, Hr_m, angles_rad, E_Pa=78.7e6, offset_m=0.0, tol_m=1e-12, max_iter=200,
                    moment_arm="distal"):
    """Flexure thicknesses and lengths by the fixed-point algorithm of section 2.3 / eq. 5.1.

    Args:
        force_N: actuator (tendon) force F at the design pose.
        H_m, w_m, Hr_m: link height H, flexure width w, routing-hole height H_r.
        angles_rad: design joint angles theta_i, shape (..., 3).
        E_Pa: flexure modulus (TPU 95A flexural modulus 78.7 MPa, section 2.3).
        offset_m: flexure length offset (0 in chapter 2, 0.5 mm in eq. 5.1).
        tol_m: convergence tolerance on max |t_new - t|.
        max_iter: iteration limit.
        moment_arm: ``"distal"`` (t_3 sets the arm, reproduces Table 5.1) or ``"per_joint"``.

    Scalar parameters broadcast against the leading axes of ``angles_rad`` (batch).
    Raises ``ValueError`` naming the argument for non-positive or non-finite input, for
    H_r <= t_i/2 or t_i >= H at convergence, and for no convergence. (At a fixed point
    L_f,i > 0 whenever H_r > t_3/2, since t_i^3 is proportional to L_f,i M.)

    >>> d = design_flexures(15.0, 10e-3, 15e-3, 9e-3, np.radians(PRINTED_ANGLES_DEG))
    >>> round(d.t_m[0] * 1e3, 4)  # thesis Table 2.1, design 2
    2.1208
    """
    check_positive(force_N=force_N, H_m=H_m, w_m=w_m, Hr_m=Hr_m, angles_rad=angles_rad, E_Pa=E_Pa, tol_m=tol_m)
    check_interval("offset_m", offset_m, 0.0)
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if moment_arm not in _MOMENT_ARMS:
        raise ValueError(f"moment_arm must be one of {_MOMENT_ARMS}, got {moment_arm!r}")
    theta = np.asarray(angles_rad, dtype=float)
    if theta.ndim == 0 or theta.shape[-1] != 3:
        raise ValueError(f"angles_rad must have shape (..., 3), got shape {theta.shape}")
    F, H, w, Hr, E, off = (np.asarray(v, dtype=float)[..., None] for v in (force_N, H_m, w_m, Hr_m, E_Pa, offset_m))

    t = np.broadcast_to(H / 10.0, np.broadcast(theta, F, H, w, Hr, E, off).shape)  # step 2: initial t_o
    for iterations in range(1, max_iter + 1):
        arm_t = t if moment_arm == "per_joint" else t[..., 2:3]
        M = F * (Hr - arm_t / 2)  # step 3; tau_i = M (step 5)
        Lf = (H - t) * theta + off  # step 4, eq. 5.1
        t_new = np.cbrt(12.0 * Lf * M / (E * w * theta))  # step 6, eq. 2.49
        converged = np.max(np.abs(t_new - t)) <= tol_m
        t = t_new
        if converged:
            break
    else:
        raise ValueError(f"flexure design did not converge to tol_m={tol_m!r} within max_iter={max_iter!r}")

    Lf = (H - t) * theta + off
    if np.any(Hr <= t / 2):
        raise ValueError(f"Hr_m={Hr_m!r} is not above the flexure mid-plane t/2 at convergence (t = {t!r} m)")
    if np.any(t >= H):
        raise ValueError(f"H_m={H_m!r} is not above the converged flexure thickness t = {t!r} m")
    return FlexureDesign(t_m=_split(t), Lf_m=_split(Lf), iterations=iterations)


def flexure_stress_Pa(force_N, t_m, w_m, Hr_m):
    """Maximum bending stress of a flexure, eq. 5.3: sigma = 6 F t (H_r - t/2) / (w t^3).

    (eq. 5.2, sigma = M y / I, with M = F (H_r - t/2), y = t/2, I = w t^3 / 12.)
    """
    check_positive(force_N=force_N, t_m=t_m, w_m=w_m, Hr_m=Hr_m)
    F, t, w, Hr = (np.asarray(v, dtype=float) for v in (force_N, t_m, w_m, Hr_m))
    return 6.0 * F * t * (Hr - t / 2) / (w * t**3)
