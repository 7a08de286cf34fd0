"""SMA wire and coil parameters: coil geometry, thermal model, phase kinetics, force law.

Thesis chapter 3 and section 4.2; optional physics from the Dynalloy Flexinol data sheet
(docs/model.md §3). Temperatures are in kelvin inside the code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .base import ParameterError, check_fields, check_choice, check_nonnegative, check_positive, param

KELVIN_OFFSET = 273.15


@dataclass(frozen=True)
class CoilParams:
    """Geometry of the wound NiTi coil (thesis Table 3.2, coil 2)."""

    d_m: float = param("wire diameter d")
    D_m: float = param("mean coil diameter D (eq. 3.14)")
    n_loops: float = param("total number of active loops n of the whole (doubled-back) coil")
    alpha_i_rad: float = param("initial (trained) pitch angle alpha_i")

    def __post_init__(self) -> None:
        check_fields(self)
        check_positive(self, "d_m", "D_m", "n_loops")
        check_nonnegative(self, "alpha_i_rad")
        if self.alpha_i_rad >= math.pi / 2:
            raise ParameterError("CoilParams.alpha_i_rad: pitch angle must be below 90 degrees")
        if self.D_m <= self.d_m:
            raise ParameterError(f"CoilParams.D_m: coil diameter {self.D_m!r} must exceed the wire diameter d_m={self.d_m!r}")

    @property
    def wire_length_m(self) -> float:
        """L_w = n pi D / cos(alpha_i) (docs/model.md §3.1)."""
        return self.n_loops * math.pi * self.D_m / math.cos(self.alpha_i_rad)

    @property
    def cross_section_m2(self) -> float:
        return math.pi * self.d_m**2 / 4

    @property
    def surface_area_m2(self) -> float:
        """Lateral wire surface A = pi d L_w (eq. 4.39)."""
        return math.pi * self.d_m * self.wire_length_m

    @property
    def n_half(self) -> float:
        """Loops per half of the doubled-back coil (section 3.1.3)."""
        return self.n_loops / 2


@dataclass(frozen=True)
class ThermalParams:
    """Lumped thermal model m c dT/dt = i^2 R - h A (T - T_amb) - m L_h dxi/dt (eq. 4.44)."""

    T_amb_K: float = param("ambient temperature")
    rho_kg_m3: float = param("NiTi density (Table 4.2)")
    c_J_kgK: float = param("NiTi specific heat (Table 4.2)")
    h_W_m2K: float = param("convection coefficient used when convection='constant' (Table 4.2)")
    convection: str = param("'constant' (h_W_m2K) or 'churchill_chu' (natural convection, horizontal cylinder)")
    convection_scale: float = param("multiplier on the convection coefficient of either law, h_W_m2K or "
                                     "Churchill-Chu (coil shielding, drafts; domain randomization)", default=1.0)
    emissivity: float = param("wire emissivity for radiation to ambient (0 = no radiation)", default=0.0)
    resistance: str = param("'constant' (R_ohm) or 'phase' (resistivity mixed by austenite fraction)", default="constant")
    R_ohm: float = param("constant wire resistance (Table 4.2)", default=3.8)
    resistivity_M_ohm_m: float = param("martensite resistivity (Dynalloy: 80 micro-ohm cm)", default=80e-8)
    resistivity_A_ohm_m: float = param("austenite resistivity (Dynalloy: 100 micro-ohm cm)", default=100e-8)
    latent_heat_J_kg: float = param("latent heat of transformation (Dynalloy 24.2 J/g; 0 = off)", default=0.0)

    def __post_init__(self) -> None:
        check_fields(self)
        check_positive(self, "T_amb_K", "rho_kg_m3", "c_J_kgK", "h_W_m2K", "convection_scale",
                       "R_ohm", "resistivity_M_ohm_m", "resistivity_A_ohm_m")
        check_nonnegative(self, "emissivity", "latent_heat_J_kg")
        check_choice(self, "convection", ("constant", "churchill_chu"))
        check_choice(self, "resistance", ("constant", "phase"))
        if self.emissivity > 1:
            raise ParameterError("ThermalParams.emissivity: must be within [0, 1]")


@dataclass(frozen=True)
class KineticsParams:
    """Transformation temperatures of the phase kinetics (eq. 4.45 and docs/model.md §3.2).

    Heating follows the major curve As -> Af, cooling Ms -> Mf. With Ms = Af and Mf = As
    the model is exactly eq. 4.45 (no hysteresis).
    """

    As_K: float = param("austenite start temperature")
    Af_K: float = param("austenite finish temperature")
    Ms_K: float = param("martensite start temperature (on cooling)")
    Mf_K: float = param("martensite finish temperature (on cooling)")
    stress_shift_M_K_per_MPa: float = param(
        "Clausius-Clapeyron shift of Ms and Mf (1 / C_M) per MPa of the coil's nominal shear stress "
        "tau = 8 (F/2) D / (pi d^3) (eq. 3.1 solved for tau, each half carrying F/2; docs/model.md §3.2); "
        "0 = stress-free", default=0.0)
    stress_shift_A_K_per_MPa: float = param(
        "Clausius-Clapeyron shift of As and Af (1 / C_A) per MPa of the same shear stress; 0 = stress-free",
        default=0.0)

    def __post_init__(self) -> None:
        check_fields(self)
        check_positive(self, "As_K", "Af_K", "Ms_K", "Mf_K")
        check_nonnegative(self, "stress_shift_M_K_per_MPa", "stress_shift_A_K_per_MPa")
        if self.As_K >= self.Af_K:
            raise ParameterError(f"KineticsParams: As_K ({self.As_K}) must be below Af_K ({self.Af_K})")
        if self.Mf_K >= self.Ms_K:
            raise ParameterError(f"KineticsParams: Mf_K ({self.Mf_K}) must be below Ms_K ({self.Ms_K})")
        if self.Ms_K > self.Af_K or self.Mf_K > self.As_K:
            raise ParameterError("KineticsParams: cooling curve must not lie above the heating curve (Ms_K <= Af_K, Mf_K <= As_K)")

    @property
    def hysteretic(self) -> bool:
        return not (self.Ms_K == self.Af_K and self.Mf_K == self.As_K)


@dataclass(frozen=True)
class ForceParams:
    """Coil force law and mounting.

    ``model='thesis'``: F = max(0, xi F_Au - k (delta_max - delta)) (eq. 4.46–4.48, clamped).
    ``model='two_state'``: F = max(0, xi F_A(delta) + (1 - xi) F_M(delta)) with the measured
    austenite fit F_A = k delta and the Cho martensite curve (eq. 3.1–3.5) for each half of
    the doubled-back coil.
    """

    model: str = param("'thesis' or 'two_state'")
    delta0_m: float = param("mounting stretch with the finger straight: coil stretch plus tendon stretch "
                            "(the coil stretch itself for a rigid tendon, k_t = inf)")
    k_N_m: float = param("active (austenite) stiffness k (eq. 4.48)")
    delta_max_m: float = param("deflection at which F_Au is measured (eq. 4.47)")
    G_M_Pa: float = param("martensite shear modulus (Table 3.1)", default=6.98e9)
    nu: float = param("Poisson's ratio (Table 3.1)", default=0.33)
    gamma_L: float = param("maximum residual (detwinning) shear strain (Table 3.1)", default=0.05)
    tau_Ms_cr_Pa: float = param("martensite detwinning start stress (Table 3.1)", default=72.4e6)
    tau_Mf_cr_Pa: float = param("martensite detwinning finish stress (Table 3.1)", default=114e6)
    k_t_N_m: float = param("series stiffness of the tendon path (tendon, knots, anchors) between the coil "
                           "mount and the tip: delta = delta0 - Delta(theta) - F / k_t (docs/model.md §2.4); "
                           "inf = rigid tendon", default=math.inf)

    def __post_init__(self) -> None:
        check_fields(self)
        check_choice(self, "model", ("thesis", "two_state"))
        if not (isinstance(self.k_t_N_m, (int, float)) and self.k_t_N_m > 0 and not math.isnan(self.k_t_N_m)):
            raise ParameterError(f"ForceParams.k_t_N_m: must be > 0 (inf = rigid tendon), got {self.k_t_N_m!r}")
        check_positive(self, "delta0_m", "k_N_m", "delta_max_m", "G_M_Pa", "tau_Ms_cr_Pa", "tau_Mf_cr_Pa")
        check_nonnegative(self, "gamma_L", "nu")
        if self.tau_Ms_cr_Pa >= self.tau_Mf_cr_Pa:
            raise ParameterError("ForceParams: tau_Ms_cr_Pa must be below tau_Mf_cr_Pa")
        if self.nu >= 0.5:
            raise ParameterError("ForceParams.nu: Poisson's ratio must be below 0.5")

    @property
    def tendon_compliance_m_N(self) -> float:
        """1 / k_t (0 for a rigid tendon)."""
        return 0.0 if math.isinf(self.k_t_N_m) else 1.0 / self.k_t_N_m

    @property
    def F_Au_N(self) -> float:
        """Austenite force at delta_max, F_Au = k delta_max (eq. 4.48)."""
        return self.k_N_m * self.delta_max_m
