"""Parameters, presets and provenance (docs/model.md §7), YAML overrides and validation.

The numbers below are copied from docs/model.md §2-§4, §7 and the thesis tables they cite; the test
checks the presets against them, never the other way round.
"""

import dataclasses
import math

import pytest

from sma_grip_env.params import (
    DEFAULT,
    PRESETS,
    THESIS,
    UNCALIBRATED,
    KineticsParams,
    ParameterError,
    Source,
    load_preset,
    override,
)
from sma_grip_env.params.base import STATUSES

MM = 1e-3
C0 = 273.15

# docs/model.md §7.1 `thesis`: Table 2.1 "15 N", Table 2.2 (15 N print), Table 4.1, Table 4.2, coil 2,
# eq. 4.45 (As 70 C, Af 90 C, no hysteresis), eq. 4.46-4.48 (k 256.54 N/m, delta 90 mm).
THESIS_VALUES = {
    "finger.L0_m": 33.87 * MM, "finger.L1_m": 19.07 * MM, "finger.L2_m": 15.01 * MM, "finger.L3_m": 14.67 * MM,
    "finger.t_m": (2.1208 * MM, 2.1208 * MM, 2.1208 * MM),
    "finger.Lf_m": (11.918 * MM, 14.670 * MM, 10.542 * MM),
    "finger.H_m": 10 * MM, "finger.w_m": 15 * MM, "finger.Hr_m": 9 * MM, "finger.E_Pa": 78.7e6,
    "finger.rho_kg_m3": 1220.0, "finger.alpha_rayleigh_per_s": 396.49, "finger.beta_rayleigh_s": 1.893e-3,
    "finger.g_m_s2": 9.81, "finger.relax_stiffness_ratio": 0.0,
    "coil.d_m": 0.391 * MM, "coil.D_m": 1.961 * MM, "coil.n_loops": 68.0, "coil.alpha_i_rad": math.radians(0.06),
    "thermal.T_amb_K": 20.0 + C0, "thermal.R_ohm": 3.8, "thermal.h_W_m2K": 100.0, "thermal.c_J_kgK": 836.8,
    "thermal.rho_kg_m3": 6450.0, "thermal.latent_heat_J_kg": 0.0, "thermal.emissivity": 0.0,
    "thermal.convection": "constant", "thermal.resistance": "constant",
    "kinetics.As_K": 70.0 + C0, "kinetics.Af_K": 90.0 + C0, "kinetics.Ms_K": 90.0 + C0, "kinetics.Mf_K": 70.0 + C0,
    "force.model": "thesis", "force.delta0_m": 90 * MM, "force.delta_max_m": 90 * MM, "force.k_N_m": 256.54,
}

# docs/model.md §7.2 `default`: Table 5.1 (H 11 mm, w 18 mm, H_r 10 mm), Table 5.2 as printed, Table 2.2
# links (assumed), HT alloy 88/98/72/62 C, two-state force, latent heat 24.2 J/g, R(xi), delta0 90 mm.
DEFAULT_VALUES = {
    "finger.L0_m": 33.87 * MM, "finger.L1_m": 19.07 * MM, "finger.L2_m": 15.01 * MM, "finger.L3_m": 14.67 * MM,
    "finger.t_m": (2.068 * MM, 2.077 * MM, 2.055 * MM),
    "finger.Lf_m": (14.098 * MM, 17.103 * MM, 12.668 * MM),
    "finger.H_m": 11 * MM, "finger.w_m": 18 * MM, "finger.Hr_m": 10 * MM,
    "kinetics.As_K": 88.0 + C0, "kinetics.Af_K": 98.0 + C0, "kinetics.Ms_K": 72.0 + C0, "kinetics.Mf_K": 62.0 + C0,
    "force.model": "two_state", "force.delta0_m": 90 * MM, "force.k_N_m": 256.54,
    "thermal.latent_heat_J_kg": 24.2e3, "thermal.resistance": "phase",
    "thermal.resistivity_M_ohm_m": 80e-8, "thermal.resistivity_A_ohm_m": 100e-8,
}


def _same(a, b):
    if isinstance(b, str):
        return a == b
    if isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == pytest.approx(b, rel=1e-12, abs=0.0)


@pytest.mark.parametrize("preset", [THESIS, DEFAULT, UNCALIBRATED], ids=lambda p: p.name)
def test_every_field_has_a_source(preset):
    """docs/model.md §7: a source and a status for every value."""
    flat = preset.flat()
    assert set(flat) <= set(preset.sources), sorted(set(flat) - set(preset.sources))
    for key in flat:
        src = preset.sources[key]
        assert isinstance(src, Source) and src.ref.strip() and src.status in STATUSES
    assert all(row[3] != "(missing)" for row in preset.table())


@pytest.mark.parametrize("key", sorted(THESIS_VALUES))
def test_thesis_preset_pins_spec_numbers(key):
    assert _same(THESIS.flat()[key], THESIS_VALUES[key]), (key, THESIS.flat()[key], THESIS_VALUES[key])


@pytest.mark.parametrize("preset", [DEFAULT, UNCALIBRATED], ids=lambda p: p.name)
@pytest.mark.parametrize("key", sorted(DEFAULT_VALUES))
def test_default_preset_matches_spec(key, preset):
    assert _same(preset.flat()[key], DEFAULT_VALUES[key]), (key, preset.flat()[key], DEFAULT_VALUES[key])


def test_default_is_uncalibrated_plus_exactly_the_fitted_values():
    """The calibrated default differs from the uncalibrated preset only in the fitted values
    (status "fitted") and the relaxation time set with the fit; the uncalibrated preset keeps
    the literature values the fit started from (Table 3.1 detwinning, Table 4.2 c, data-sheet E)."""
    from sma_grip_env.params.presets import DEFAULT_FITTED

    d, u = DEFAULT.flat(), UNCALIBRATED.flat()
    changed = {k for k in d if not _same(d[k], u[k])}
    assert changed == set(DEFAULT_FITTED) | {"finger.relax_time_s"}
    assert all(DEFAULT.sources[k].status == "fitted" for k in DEFAULT_FITTED)
    assert u["thermal.c_J_kgK"] == 836.8 and u["finger.E_Pa"] == 78.7e6 and u["finger.relax_stiffness_ratio"] == 0.0
    assert u["force.tau_Ms_cr_Pa"] == 72.4e6 and u["force.gamma_L"] == 0.05


def test_default_preset_physics_switches():
    """docs/model.md §7.2 default: thermal hysteresis, two-state force, latent heat, R(xi), a correlation h."""
    th = DEFAULT.params.thermal
    assert DEFAULT.params.kinetics.hysteretic
    assert th.convection == "churchill_chu"
    assert DEFAULT.sources["finger.L1_m"].status == "assumed"  # links not printed for chapter 5
    assert PRESETS["thesis"] is THESIS and PRESETS["default"] is DEFAULT
    assert PRESETS["uncalibrated"] is UNCALIBRATED


def test_derived_quantities_from_spec_formulas():
    """l_i (docs/model.md §2.2), K_i = E w t^3/(12 L_f) (eq. 2.46-2.47), r_i = H_r - t/2 (eq. 4.50),
    F_Au = k delta_max = 23.0886 N (eq. 4.48)."""
    fp = THESIS.params.finger
    assert fp.l_m[0] == pytest.approx((11.918 / 2 + 19.07 + 14.670 / 2) * MM, rel=1e-12)
    assert fp.l_m[2] == pytest.approx((10.542 / 2 + 14.67) * MM, rel=1e-12)
    assert fp.K_Nm_per_rad[1] == pytest.approx(78.7e6 * 15e-3 * (2.1208e-3) ** 3 / (12 * 14.670e-3), rel=1e-12)
    assert fp.r_m[0] == pytest.approx((9 - 2.1208 / 2) * MM, rel=1e-12)
    assert THESIS.params.force.F_Au_N == pytest.approx(23.0886, abs=1e-4)
    assert fp.m_kg[0] == pytest.approx(1220 * 19.07e-3 * 10e-3 * 15e-3, rel=1e-12)


def test_yaml_override(tmp_path):
    path = tmp_path / "cooler.yaml"
    path.write_text("base: thesis\nthermal:\n  h_W_m2K: 80\nkinetics:\n  Ms_K: 355.15\n  Mf_K: 335.15\n"
                    "finger:\n  t_m: [0.002, 0.0021, 0.0022]\n")
    p = load_preset(path)
    assert p.name == "cooler"
    assert p.params.thermal.h_W_m2K == 80.0 and isinstance(p.params.thermal.h_W_m2K, float)
    assert p.params.kinetics.Ms_K == 355.15 and p.params.kinetics.hysteretic
    assert p.params.finger.t_m == (0.002, 0.0021, 0.0022)
    # untouched values stay, overridden ones are marked
    assert p.params.thermal.R_ohm == 3.8 and p.params.coil == THESIS.params.coil
    assert p.sources["thermal.h_W_m2K"].status == "assumed" and "override" in p.sources["thermal.h_W_m2K"].ref
    assert p.sources["thermal.R_ohm"] == THESIS.sources["thermal.R_ohm"]
    assert set(p.flat()) <= set(p.sources)
    # the base preset is not modified
    assert THESIS.params.thermal.h_W_m2K == 100.0
    # the default base
    path2 = tmp_path / "d.yml"
    path2.write_text("thermal:\n  convection_scale: 1.1\n")
    assert load_preset(path2).params.thermal.convection_scale == 1.1
    assert load_preset(path2).params.force.model == "two_state"
    assert load_preset("thesis") is THESIS and load_preset(DEFAULT) is DEFAULT


@pytest.mark.parametrize("body, key", [
    ("base: thesis\nthermal:\n  h_W_m2: 80\n", "h_W_m2"),                   # unknown key
    ("base: thesis\nthermals:\n  h_W_m2K: 80\n", "thermals"),               # unknown subsystem
    ("base: thesis\nkinetics:\n  As_K: 363.15\n", "As_K"),                  # As >= Af
    ("base: thesis\nkinetics:\n  As_K: 370.0\n", "As_K"),                   # As > Af
    ("base: default\nkinetics:\n  Mf_K: 345.15\n", "Mf_K"),                 # Mf >= Ms
    ("base: thesis\nfinger:\n  L1_m: -0.019\n", "L1_m"),                    # negative length
    ("base: thesis\nfinger:\n  Lf_m: [0.01, -0.01, 0.01]\n", "Lf_m"),      # negative flexure
    ("base: thesis\nthermal:\n  R_ohm: .nan\n", "R_ohm"),                   # NaN
    ("base: thesis\nfinger:\n  E_Pa: .inf\n", "E_Pa"),                      # inf
    ("base: thesis\ncoil:\n  d_m: 0.0\n", "d_m"),                           # zero
    ("base: thesis\nthermal:\n  convection: draft\n", "convection"),        # bad choice
    ("base: thesis\nfinger:\n  t_m: 0.002\n", "t_m"),                       # scalar for a triple
    ("base: nonsense\n", "nonsense"),                                       # unknown base
])
def test_yaml_rejects_bad_values_naming_the_key(tmp_path, body, key):
    path = tmp_path / "bad.yaml"
    path.write_text(body)
    with pytest.raises(ParameterError, match=key):
        load_preset(path)


def test_direct_construction_rejects_nonphysical_values():
    fp = THESIS.params.finger
    with pytest.raises(ParameterError, match="L2_m"):
        dataclasses.replace(fp, L2_m=-1e-3)
    with pytest.raises(ParameterError, match="H_m"):
        dataclasses.replace(fp, H_m=float("nan"))
    with pytest.raises(ParameterError, match="t_m"):
        dataclasses.replace(fp, t_m=(2e-3, 2e-3, 12e-3))  # thicker than H
    with pytest.raises(ParameterError, match="As_K"):
        KineticsParams(As_K=363.15, Af_K=363.15, Ms_K=363.15, Mf_K=343.15)
    with pytest.raises(ParameterError, match="Mf_K"):
        KineticsParams(As_K=343.15, Af_K=363.15, Ms_K=343.15, Mf_K=343.15)
    with pytest.raises(ParameterError, match="emissivity"):
        dataclasses.replace(THESIS.params.thermal, emissivity=1.5)
    with pytest.raises(ParameterError, match="T_amb_K"):
        dataclasses.replace(THESIS.params.thermal, T_amb_K=-5.0)
    with pytest.raises(ParameterError, match="unknown parameter"):
        override(THESIS, {"finger": {"nope": 1.0}})
    with pytest.raises(ParameterError, match="Mf_K"):
        # the wire could never return to martensite below ambient
        override(THESIS, {"thermal": {"T_amb_K": 350.0}})


def test_unknown_preset_name():
    with pytest.raises(ParameterError, match="nosuch"):
        load_preset("nosuch")
    with pytest.raises(ParameterError, match="missing.yaml"):
        load_preset("/nonexistent/missing.yaml")
