"""Named, complete parameter sets with a source and a status for every value (docs/model.md §7).

* ``thesis``  — the chapter 4 simulation pinned exactly (15 N finger of Table 2.1/2.2,
  coil 2, Table 4.2 thermal values, eq. 4.45 kinetics, the linear force law of eq. 4.47).
* ``default`` — the realistic chapter 5 finger (Table 5.1/5.2) with thermal hysteresis,
  the two-state coil force, latent heat, phase-dependent resistance, natural convection and
  hysteretic (Eyring standard-linear-solid) flexures, calibrated to the chapter 5
  integration test (:data:`DEFAULT_FITTED`, docs/validation.md). ``SMAGrip-v0`` uses it.
* ``uncalibrated`` — the same model with the literature / data-sheet values before the
  fit and elastic flexures: the starting point of ``agents/calibrate.py``.

YAML overrides (``configs/*.yaml``)::

    base: default            # preset to start from
    thermal:
      convection_scale: 1.1
    kinetics:
      Ms_K: 346.15

Unknown keys and non-physical values raise :class:`ParameterError` naming the key.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .base import ParameterError, Source, replace_checked
from .finger import FingerParams
from .sma import KELVIN_OFFSET, CoilParams, ForceParams, KineticsParams, ThermalParams

MM = 1e-3


@dataclass(frozen=True)
class ModelParams:
    """All physical parameters of the coupled SMA–finger model."""

    finger: FingerParams
    coil: CoilParams
    thermal: ThermalParams
    kinetics: KineticsParams
    force: ForceParams

    def __post_init__(self) -> None:
        kin, th = self.kinetics, self.thermal
        if kin.Mf_K <= th.T_amb_K:
            raise ParameterError(
                f"kinetics.Mf_K ({kin.Mf_K} K) must be above thermal.T_amb_K ({th.T_amb_K} K): "
                "the wire could never return to martensite")


@dataclass(frozen=True)
class Preset:
    name: str
    params: ModelParams
    sources: Mapping[str, Source] = field(default_factory=dict)

    def flat(self) -> dict[str, Any]:
        """{"finger.L0_m": value, ...} for every field."""
        out: dict[str, Any] = {}
        for sub in dataclasses.fields(self.params):
            obj = getattr(self.params, sub.name)
            for f in dataclasses.fields(obj):
                out[f"{sub.name}.{f.name}"] = getattr(obj, f.name)
        return out

    def table(self) -> list[tuple[str, Any, str, str, str]]:
        """Rows (key, value, description, source, status) for the docs."""
        rows = []
        for sub in dataclasses.fields(self.params):
            obj = getattr(self.params, sub.name)
            for f in dataclasses.fields(obj):
                key = f"{sub.name}.{f.name}"
                src = self.sources.get(key, Source("(missing)", "assumed"))
                rows.append((key, getattr(obj, f.name), f.metadata.get("doc", ""), src.ref, src.status))
        return rows


def _C(celsius: float) -> float:
    return celsius + KELVIN_OFFSET


T = Source
_TH = "thesis"

THESIS_SOURCES: dict[str, Source] = {
    "finger.L0_m": T("Table 2.2, 15 N print", _TH),
    "finger.L1_m": T("Table 2.2, 15 N print", _TH),
    "finger.L2_m": T("Table 2.2, 15 N print", _TH),
    "finger.L3_m": T("Table 2.2, 15 N print", _TH),
    "finger.t_m": T("Table 2.1, design 2 (15 N)", _TH),
    "finger.Lf_m": T("Table 2.1, design 2 (15 N)", _TH),
    "finger.H_m": T("recovered by reproducing Table 2.1 (docs/model.md §4.1)", "derived"),
    "finger.w_m": T("recovered by reproducing Table 2.1 (docs/model.md §4.1)", "derived"),
    "finger.Hr_m": T("recovered by reproducing Table 2.1 (docs/model.md §4.1)", "derived"),
    "finger.E_Pa": T("section 2.3, Ultimaker TPU 95A flexural modulus", _TH),
    "finger.rho_kg_m3": T("Ultimaker TPU 95A data sheet, solid print assumed (docs/model.md §2.6)", "data sheet"),
    "finger.alpha_rayleigh_per_s": T("Table 4.1", _TH),
    "finger.beta_rayleigh_s": T("Table 4.1", _TH),
    "finger.g_m_s2": T("section 4.1.1 (gravity on)", _TH),
    "finger.relax_stiffness_ratio": T("elastic flexures in chapter 4", _TH),
    "finger.relax_time_s": T("unused when relax_stiffness_ratio = 0", "assumed"),
    "finger.relax_flow_angle_rad": T("unused when relax_stiffness_ratio = 0 (linear dashpot)", "assumed"),
    "finger.contact_stiffness_Nm_per_rad": T("chapter 4 models no link contact (section 2.2.6: self contact not "
                                             "considered)", _TH),
    "finger.contact_smoothing_rad": T("unused without contact", "assumed"),
    "coil.d_m": T("Table 3.2 coil 2 / section 3.1.3 (0.015 in Flexinol)", _TH),
    "coil.D_m": T("eq. 3.14", _TH),
    "coil.n_loops": T("section 3.1.3 / Table 3.2 coil 2 (2 x 34)", _TH),
    "coil.alpha_i_rad": T("Table 3.2 coil 2 (0.06 deg)", _TH),
    "thermal.T_amb_K": T("Table 4.2 (the table's '293 K' read as 20 C)", _TH),
    "thermal.rho_kg_m3": T("Table 4.2", _TH),
    "thermal.c_J_kgK": T("Table 4.2", _TH),
    "thermal.h_W_m2K": T("Table 4.2", _TH),
    "thermal.convection": T("section 4.2, constant h", _TH),
    "thermal.convection_scale": T("no correction of the constant h", "assumed"),
    "thermal.emissivity": T("section 4.2: convection only", _TH),
    "thermal.resistance": T("section 4.3.1: static resistance", _TH),
    "thermal.R_ohm": T("Table 4.2", _TH),
    "thermal.resistivity_M_ohm_m": T("Dynalloy Flexinol data sheet (unused: constant R)", "data sheet"),
    "thermal.resistivity_A_ohm_m": T("Dynalloy Flexinol data sheet (unused: constant R)", "data sheet"),
    "thermal.latent_heat_J_kg": T("section 4.2: no latent heat", _TH),
    "kinetics.As_K": T("Table 4.2 ('K' there means C)", _TH),
    "kinetics.Af_K": T("Table 4.2 ('K' there means C)", _TH),
    "kinetics.Ms_K": T("eq. 4.45: no thermal hysteresis (Ms = Af)", _TH),
    "kinetics.Mf_K": T("eq. 4.45: no thermal hysteresis (Mf = As)", _TH),
    "kinetics.stress_shift_M_K_per_MPa": T("section 4.2: stress-free transformation temperatures", _TH),
    "kinetics.stress_shift_A_K_per_MPa": T("section 4.2: stress-free transformation temperatures", _TH),
    "force.model": T("eq. 4.46-4.48, clamped at F >= 0 (docs/model.md §3.3)", _TH),
    "force.delta0_m": T("section 4.3.1 (delta_max = 90 mm)", _TH),
    "force.k_N_m": T("eq. 4.48", _TH),
    "force.delta_max_m": T("eq. 4.48", _TH),
    "force.G_M_Pa": T("Table 3.1 (unused by the thesis law)", _TH),
    "force.nu": T("Table 3.1 (unused by the thesis law)", _TH),
    "force.gamma_L": T("Table 3.1 (unused by the thesis law)", _TH),
    "force.tau_Ms_cr_Pa": T("Table 3.1 (unused by the thesis law)", _TH),
    "force.tau_Mf_cr_Pa": T("Table 3.1 (unused by the thesis law)", _TH),
    "force.k_t_N_m": T("eq. 4.49-4.50: rigid tendon (inf)", _TH),
}

THESIS = Preset(
    name="thesis",
    params=ModelParams(
        finger=FingerParams(
            L0_m=33.87 * MM, L1_m=19.07 * MM, L2_m=15.01 * MM, L3_m=14.67 * MM,
            t_m=(2.1208 * MM,) * 3, Lf_m=(11.918 * MM, 14.670 * MM, 10.542 * MM),
            H_m=10 * MM, w_m=15 * MM, Hr_m=9 * MM, E_Pa=78.7e6, rho_kg_m3=1220.0,
            alpha_rayleigh_per_s=396.49, beta_rayleigh_s=1.893e-3, g_m_s2=9.81,
        ),
        coil=CoilParams(d_m=0.391 * MM, D_m=1.961 * MM, n_loops=68.0, alpha_i_rad=math.radians(0.06)),
        thermal=ThermalParams(T_amb_K=_C(20.0), rho_kg_m3=6450.0, c_J_kgK=836.8, h_W_m2K=100.0,
                              convection="constant", resistance="constant", R_ohm=3.8, latent_heat_J_kg=0.0),
        kinetics=KineticsParams(As_K=_C(70.0), Af_K=_C(90.0), Ms_K=_C(90.0), Mf_K=_C(70.0)),
        force=ForceParams(model="thesis", delta0_m=90 * MM, k_N_m=256.54, delta_max_m=90 * MM),
    ),
    sources=THESIS_SOURCES,
)

_ASSUMED_LINKS = T("not printed for the chapter 5 finger: Table 2.2 (15 N print) assumed (docs/model.md §7.2)", "assumed")
UNCALIBRATED_SOURCES: dict[str, Source] = {
    **THESIS_SOURCES,
    "finger.L0_m": _ASSUMED_LINKS, "finger.L1_m": _ASSUMED_LINKS,
    "finger.L2_m": _ASSUMED_LINKS, "finger.L3_m": _ASSUMED_LINKS,
    "finger.t_m": T("Table 5.2 (as printed)", _TH),
    "finger.Lf_m": T("Table 5.2 (as printed)", _TH),
    "finger.H_m": T("Table 5.1", _TH),
    "finger.w_m": T("Table 5.1", _TH),
    "finger.Hr_m": T("recovered by reproducing Table 5.1 (docs/model.md §4.1)", "derived"),
    "finger.alpha_rayleigh_per_s": T("Table 4.1 (measured on the 15 N finger, assumed to carry over)", "assumed"),
    "finger.beta_rayleigh_s": T("Table 4.1 (measured on the 15 N finger, assumed to carry over)", "assumed"),
    "finger.relax_stiffness_ratio": T("elastic flexures (the calibrated flexures are preset default)", "assumed"),
    "finger.contact_stiffness_Nm_per_rad": T(
        "links touch at L_f,i / (H - t_i) (section 2.3 step 4); stiff stop, ~200 x the relaxed flexure "
        "stiffness: under the largest tendon torque (~0.2 N m) it penetrates ~1.7 deg (docs/model.md §2.10)",
        "assumed"),
    "finger.contact_smoothing_rad": T("0.01 rad (0.57 deg) smooth onset of the stop (docs/model.md §2.10)",
                                      "assumed"),
    "thermal.h_W_m2K": T("unused: Churchill-Chu correlation", "assumed"),
    "thermal.convection": T("Churchill & Chu (1975) horizontal cylinder (docs/model.md §3.1)", "literature"),
    "thermal.convection_scale": T("no correction (the fitted one is preset default)", "assumed"),
    "thermal.emissivity": T("oxidised NiTi, a few W/m2K equivalent (docs/model.md §3.1)", "assumed"),
    "thermal.resistance": T("Dynalloy Flexinol data sheet: phase-dependent resistivity", "data sheet"),
    "thermal.R_ohm": T("unused: phase-dependent resistance", "thesis"),
    "thermal.resistivity_M_ohm_m": T("Dynalloy Flexinol data sheet, 80 micro-ohm cm", "data sheet"),
    "thermal.resistivity_A_ohm_m": T("Dynalloy Flexinol data sheet, 100 micro-ohm cm", "data sheet"),
    "thermal.latent_heat_J_kg": T("Dynalloy Flexinol data sheet, 24.2 J/g", "data sheet"),
    "kinetics.As_K": T("Dynalloy HT (90 C) alloy, second-hand (docs/model.md §3.2)", "data sheet"),
    "kinetics.Af_K": T("Dynalloy HT (90 C) alloy, second-hand (docs/model.md §3.2)", "data sheet"),
    "kinetics.Ms_K": T("Dynalloy HT (90 C) alloy, second-hand (docs/model.md §3.2)", "data sheet"),
    "kinetics.Mf_K": T("Dynalloy HT (90 C) alloy, second-hand (docs/model.md §3.2)", "data sheet"),
    "force.model": T("two-state model, section 3.1.1 / docs/model.md §3.3", _TH),
    "force.k_N_m": T("eq. 4.48: measured austenite fit F_A = k delta (Fig. 4.4)", _TH),
    "force.G_M_Pa": T("Table 3.1", _TH),
    "force.nu": T("Table 3.1", _TH),
    "force.gamma_L": T("Table 3.1", _TH),
    "force.tau_Ms_cr_Pa": T("Table 3.1", _TH),
    "force.tau_Mf_cr_Pa": T("Table 3.1", _TH),
}

UNCALIBRATED = Preset(
    name="uncalibrated",
    params=ModelParams(
        finger=dataclasses.replace(
            THESIS.params.finger,
            t_m=(2.068 * MM, 2.077 * MM, 2.055 * MM), Lf_m=(14.098 * MM, 17.103 * MM, 12.668 * MM),
            H_m=11 * MM, w_m=18 * MM, Hr_m=10 * MM, contact_stiffness_Nm_per_rad=10.0, contact_smoothing_rad=0.01,
        ),
        coil=THESIS.params.coil,
        thermal=dataclasses.replace(
            THESIS.params.thermal, convection="churchill_chu", emissivity=0.3,
            resistance="phase", latent_heat_J_kg=24.2e3,
        ),
        kinetics=KineticsParams(As_K=_C(88.0), Af_K=_C(98.0), Ms_K=_C(72.0), Mf_K=_C(62.0)),
        force=ForceParams(model="two_state", delta0_m=90 * MM, k_N_m=256.54, delta_max_m=90 * MM),
    ),
    sources=UNCALIBRATED_SOURCES,
)

#: Values fitted to the chapter 5 integration test (thesis Table 5.3, section 5.3: 1.7 A for
#: 3 s from delta0 = 90 mm) by ``agents/calibrate.py``; docs/validation.md has the
#: comparison. Ranges are those of ``sma_grip_env.calibration.FIT_PARAMETERS``.
DEFAULT_FITTED: dict[str, float] = {
    "thermal.c_J_kgK": 476.0,
    "thermal.convection_scale": 0.312,
    "finger.E_Pa": 55.7e6,
    "finger.relax_stiffness_ratio": 2.98,
    "finger.relax_flow_angle_rad": 0.0163,
    "force.tau_Ms_cr_Pa": 62.4e6,
    "force.tau_Mf_cr_Pa": 132e6,
    "force.gamma_L": 0.0576,
    "force.k_t_N_m": 2250.0,
    "kinetics.stress_shift_M_K_per_MPa": 0.0325,
    "kinetics.stress_shift_A_K_per_MPa": 0.00843,
}
_FIT = "fitted to thesis Table 5.3 / section 5.3 (agents/calibrate.py, docs/validation.md)"
DEFAULT_SOURCES: dict[str, Source] = {**UNCALIBRATED_SOURCES}
DEFAULT_SOURCES.update({
    "thermal.c_J_kgK": T(_FIT, "fitted", "range 450-840 J/kgK: Dulong-Petit 6R/M = 468, calorimetry ~450-550, "
                         "Dynalloy/thesis 836.8 the upper end; 1.7 A for 3 s cannot transform the wire with 836.8"),
    "thermal.convection_scale": T(_FIT, "fitted", "range 0.3-1.5 x Churchill-Chu of the straight wire (0.3: "
                                  "Churchill-Chu at the coil's outer diameter on the wire's area, the most "
                                  "pessimistic estimate): h about 16-18 W/m2K at 50-100 K above ambient; below a "
                                  "still-air coil's 0.55-0.9, likely standing in for the unfitted latent heat "
                                  "(docs/validation.md §1.2)"),
    "finger.E_Pa": T(_FIT, "fitted", "range 25-80 MPa: the relaxed (long-time) modulus of the SLS flexures; the "
                     "data-sheet flexural modulus 78.7 MPa (a ~1 min test) is the upper end"),
    "finger.relax_stiffness_ratio": T(_FIT, "fitted", "range 0.5-100 (log): Maxwell-branch stiffness / relaxed "
                                      "stiffness (instantaneous modulus E (1 + ratio))"),
    "finger.relax_time_s": T("set with the fit: no linear relaxation on the test's time scale (fits gave 1e6-1e7 s)",
                             "assumed"),
    "finger.relax_flow_angle_rad": T(_FIT, "fitted", "range 1e-5-0.3 rad (log): Eyring flow angle of the Maxwell "
                                     "dashpot (rate-dependent yield: return branch far below the pull branch)"),
    "force.tau_Ms_cr_Pa": T(_FIT, "fitted", "range 40-120 MPa (Table 3.1: 72.4; Brinson 100 MPa tensile = 58 shear)"),
    "force.tau_Mf_cr_Pa": T(_FIT, "fitted", "range 60-200 MPa (Table 3.1: 114; Brinson 170 MPa tensile = 98 shear)"),
    "force.gamma_L": T(_FIT, "fitted", "range 0.02-0.12 (Table 3.1: 0.05); detwinning lasts to ~80 mm as the "
                       "thesis's coils did (section 3.5)"),
    "force.k_t_N_m": T(_FIT, "fitted", "range 500-50000 N/m (log): series stiffness of the tendon path; ~200 mm of "
                       "0.5 mm nylon line is 2-3 N/mm (the chapter 5 tendon is not named; chapter 2's coated copper "
                       "~40 N/mm)"),
    "kinetics.stress_shift_M_K_per_MPa": T(_FIT, "fitted", "range 0-0.35 K/MPa of nominal coil shear stress; "
                                           "literature NiTi 0.17-0.35 (5-10 MPa/K tensile): the fit's effective "
                                           "value is ~10x lower (docs/validation.md §1.2)"),
    "kinetics.stress_shift_A_K_per_MPa": T(_FIT, "fitted", "range 0-0.35 K/MPa: heating curve shifts less than "
                                           "the cooling one (Brinson: C_A 13.8 vs C_M 8 MPa/K)"),
})

def _nested(flat: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """{"thermal.c_J_kgK": v} -> {"thermal": {"c_J_kgK": v}}."""
    out: dict[str, dict[str, Any]] = {}
    for key, value in flat.items():
        sub, name = key.split(".")
        out.setdefault(sub, {})[name] = value
    return out


DEFAULT = Preset(
    name="default",
    params=replace_checked(UNCALIBRATED.params, _nested({**DEFAULT_FITTED, "finger.relax_time_s": 1e6})),
    sources=DEFAULT_SOURCES,
)

PRESETS: dict[str, Preset] = {"thesis": THESIS, "default": DEFAULT, "uncalibrated": UNCALIBRATED}


def override(preset: Preset, overrides: Mapping[str, Any], name: str | None = None) -> Preset:
    """A new preset with nested overrides {subsystem: {field: value}} applied and checked.

    Overridden values get the status ``assumed`` with the note "user override" unless the
    mapping ``sources`` gives them a Source.
    """
    if not isinstance(overrides, Mapping):
        raise ParameterError(f"overrides: expected a mapping {{subsystem: {{field: value}}}}, got {overrides!r}")
    overrides = dict(overrides)
    sources = dict(preset.sources)
    given = overrides.pop("sources", None)
    if given is not None and not isinstance(given, Mapping):
        raise ParameterError(f"sources: expected a mapping {{'subsystem.field': {{ref, status, note}}}}, got {given!r}")
    for key, value in (given or {}).items():
        if isinstance(value, Source):
            sources[key] = value
            continue
        if not isinstance(value, Mapping) or not set(value) <= {"ref", "status", "note"} or "ref" not in value \
                or "status" not in value:
            raise ParameterError(f"sources.{key}: expected a mapping with ref, status (and note), got {value!r}")
        sources[key] = Source(**value)
    params = replace_checked(preset.params, overrides)
    for sub, fields_ in overrides.items():
        for f in fields_:
            sources.setdefault(f"{sub}.{f}", Source("user override", "assumed"))
            if sources[f"{sub}.{f}"] is preset.sources.get(f"{sub}.{f}"):
                sources[f"{sub}.{f}"] = Source("user override", "assumed")
    return Preset(name=name or f"{preset.name}+override", params=params, sources=sources)


def load_preset(name_or_path: str | Path | Preset) -> Preset:
    """A preset by name (``thesis``, ``default``) or from a YAML file with a ``base`` key."""
    if isinstance(name_or_path, Preset):
        return name_or_path
    key = str(name_or_path)
    if key in PRESETS:
        return PRESETS[key]
    path = Path(key)
    if path.suffix.lower() not in (".yaml", ".yml"):
        raise ParameterError(f"unknown preset {key!r} (known: {', '.join(PRESETS)}, or a .yaml file)")
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ParameterError(f"cannot read preset file {key!r}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"preset file {key!r} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ParameterError(f"preset file {key!r}: expected a mapping at the top level")
    base = data.pop("base", "default")
    if base not in PRESETS:
        raise ParameterError(f"{key}: unknown base preset {base!r}")
    return override(PRESETS[base], data, name=path.stem)
