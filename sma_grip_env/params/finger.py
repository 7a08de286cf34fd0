"""Finger parameters: geometry, TPU material, Rayleigh damping, flexure viscoelasticity.

Pseudo-rigid-body model (PRBM, thesis section 2.1): each beam flexure is a pin joint at
its midpoint with torsional stiffness ``K_i = E w t_i^3 / (12 L_f,i)`` (eq. 2.46–2.47).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import ParameterError, check_fields, check_nonnegative, check_positive, check_triple, param


@dataclass(frozen=True)
class FingerParams:
    """Geometry, material and damping of the 3-link compliant TPU finger."""

    L0_m: float = param("rigid length of the base link 0 (thesis Table 2.2)")
    L1_m: float = param("rigid length of link 1")
    L2_m: float = param("rigid length of link 2")
    L3_m: float = param("rigid length of link 3 (distal, to the tip)")
    t_m: tuple[float, float, float] = param("flexure thicknesses t_1..t_3")
    Lf_m: tuple[float, float, float] = param("flexure lengths L_f,1..L_f,3")
    H_m: float = param("link height H (thesis section 2.3)")
    w_m: float = param("finger (flexure) width w")
    Hr_m: float = param("height of the tendon routing hole H_r above the flexure face")
    E_Pa: float = param("flexural modulus of the TPU 95A (with relax_stiffness_ratio > 0 the relaxed, long-time "
                        "modulus; the instantaneous one is E_Pa (1 + relax_stiffness_ratio))")
    rho_kg_m3: float = param("TPU density (solid print assumed)")
    alpha_rayleigh_per_s: float = param("mass-proportional Rayleigh coefficient alpha (Table 4.1)")
    beta_rayleigh_s: float = param("stiffness-proportional Rayleigh coefficient beta (Table 4.1)")
    g_m_s2: float = param("gravitational acceleration, along -y of the base frame (0 = off)")
    relax_stiffness_ratio: float = param(
        "standard-linear-solid flexures: stiffness of the relaxing (Maxwell) branch as a "
        "fraction of K_i; 0 = purely elastic flexures", default=0.0)
    relax_time_s: float = param("relaxation time of the Maxwell branch", default=1.0)
    relax_flow_angle_rad: float = param(
        "Eyring (stress-activated) flow of the Maxwell dashpot: theta_v' = (phi / tau) "
        "sinh((theta - theta_v) / phi), linear for small over-strain and yield-like above phi "
        "(rate-independent-looking hysteresis, slow creep below it); 0 = linear dashpot", default=0.0)
    contact_stiffness_Nm_per_rad: float = param(
        "stiffness of the unilateral stop where neighbouring links touch, at the contact angle "
        "L_f,i / (H - t_i) (section 2.3 step 4; docs/model.md §2.10); 0 = no contact", default=0.0)
    contact_smoothing_rad: float = param(
        "width of the stop's smooth onset: the contact torque grows quadratically over this "
        "penetration, then linearly (a C1 force, a C2 potential)", default=0.01)

    def __post_init__(self) -> None:
        check_fields(self)
        check_triple(self, "t_m", "Lf_m")
        check_positive(self, "L0_m", "L1_m", "L2_m", "L3_m", "t_m", "Lf_m", "H_m", "w_m", "Hr_m",
                       "E_Pa", "rho_kg_m3", "relax_time_s")
        check_nonnegative(self, "alpha_rayleigh_per_s", "beta_rayleigh_s", "g_m_s2", "relax_stiffness_ratio",
                          "relax_flow_angle_rad", "contact_stiffness_Nm_per_rad")
        check_positive(self, "contact_smoothing_rad")
        if any(t >= self.H_m for t in self.t_m):
            raise ParameterError(f"FingerParams.t_m: flexure thickness {self.t_m} must be below the link height H_m={self.H_m}")
        if any(self.Hr_m <= t / 2 for t in self.t_m):
            raise ParameterError(f"FingerParams.Hr_m: routing hole must sit above the flexure mid-plane (Hr_m > t_m/2; "
                                  f"Hr_m={self.Hr_m!r}, t_m={self.t_m!r})")

    # ---- derived quantities (computed, never stored) ----
    @property
    def l_m(self) -> np.ndarray:
        """PRBM link lengths joint-to-joint and joint 3 to tip (docs/model.md §2.2):
        l1 = L_f1/2 + L1 + L_f2/2, l2 = L_f2/2 + L2 + L_f3/2, l3 = L_f3/2 + L3."""
        Lf = self.Lf_m
        return np.array([Lf[0] / 2 + self.L1_m + Lf[1] / 2,
                         Lf[1] / 2 + self.L2_m + Lf[2] / 2,
                         Lf[2] / 2 + self.L3_m])

    @property
    def joint1_x_m(self) -> float:
        """x of PRBM joint 1 in the base frame: L0 + L_f1/2."""
        return self.L0_m + self.Lf_m[0] / 2

    @property
    def K_Nm_per_rad(self) -> np.ndarray:
        """Joint torsional stiffnesses K_i = E w t_i^3 / (12 L_f,i) (eq. 2.46–2.47)."""
        t = np.asarray(self.t_m)
        return self.E_Pa * self.w_m * t**3 / (12.0 * np.asarray(self.Lf_m))

    @property
    def r_m(self) -> np.ndarray:
        """Tendon moment arms r_i = H_r - t_i/2 (eq. 4.50)."""
        return self.Hr_m - np.asarray(self.t_m) / 2

    @property
    def m_kg(self) -> np.ndarray:
        """Link masses m_i = rho L_i H w (rigid part; flexure mass neglected, docs/model.md §2.5)."""
        return self.rho_kg_m3 * np.array([self.L1_m, self.L2_m, self.L3_m]) * self.H_m * self.w_m

    @property
    def J_com_kgm2(self) -> np.ndarray:
        """Link inertias about the COM, J_i = m_i (l_i^2 + H^2) / 12 (docs/model.md §2.5, §2.6: replacing eq. 4.10)."""
        return self.m_kg * (self.l_m**2 + self.H_m**2) / 12.0

    @property
    def contact_angle_rad(self) -> np.ndarray:
        """Joint angle at which neighbouring links touch, L_f,i / (H - t_i) (section 2.3 step 4)."""
        return np.asarray(self.Lf_m) / (self.H_m - np.asarray(self.t_m))
