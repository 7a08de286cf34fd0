"""Coil force laws: thesis eq. 4.46–4.48, Cho eq. 3.1–3.5, two-state mix and doubled-back coil.

Numbers: Table 3.1 (G_A = 18.26 GPa, G_M = 6.98 GPa, nu = 0.33, gamma_L = 5 %,
tau_Ms = 72.4 MPa, tau_Mf = 114 MPa); coil 2 (docs/model.md §3.1, §3.3): d = 0.391 mm,
D = 1.961 mm, alpha_i = 0.06 deg, 34 loops per half. Eq. 4.48: F_Au = 23.0886 N at
delta_max = 90 mm, k = 256.54 N/m.
"""

import numpy as np
import pytest

from sma_grip_env.physics.coil import (
    cho_austenite_force_N,
    cho_martensite_force_N,
    detwinned_fraction,
    doubled_back_force_N,
    martensite_stress_Pa,
    pitch_angle_rad,
    shear_strain,
    thesis_force_N,
    two_state_force_N,
)

G_A, G_M, NU, GAMMA_L = 18.26e9, 6.98e9, 0.33, 0.05
TAU_S, TAU_F = 72.4e6, 114e6
D_WIRE, D_COIL, ALPHA_I, N_HALF = 0.391e-3, 1.961e-3, np.radians(0.06), 34
K, DELTA_MAX = 256.54, 0.09
GEOM = (D_WIRE, D_COIL, N_HALF, ALPHA_I)


def austenite(delta, G=G_A):
    return cho_austenite_force_N(delta, *GEOM, G, NU)


def martensite(delta, gamma_L=GAMMA_L):
    return cho_martensite_force_N(delta, *GEOM, G_M, NU, gamma_L, TAU_S, TAU_F)


def stress_to_force(tau):
    """F = pi d^3 tau / (8 D): eq. 3.1 with eq. 3.3–3.4 substituted (derived by hand)."""
    return np.pi * D_WIRE**3 * tau / (8 * D_COIL)


# ---- thesis law, eq. 4.46–4.48 ------------------------------------------------------

def test_thesis_force_values():
    assert thesis_force_N(0.09, 1.0, K, DELTA_MAX) == pytest.approx(23.0886, abs=1e-9)  # eq. 4.48
    # eq. 4.47 by hand: 0.5 * 23.0886 - 256.54 * 0.01 = 8.9789 N
    assert thesis_force_N(0.08, 0.5, K, DELTA_MAX) == pytest.approx(8.9789, abs=1e-9)
    # xi = 0 below delta_max: eq. 4.47 gives -256.54 * 0.04 = -10.26 N; the tendon clamps to 0
    assert thesis_force_N(0.05, 0.0, K, DELTA_MAX) == 0.0
    assert thesis_force_N(0.09, 0.0, K, DELTA_MAX) == pytest.approx(0.0, abs=1e-12)


def test_thesis_force_vectorised_and_checked():
    delta = np.linspace(0.0, 0.09, 7).reshape(7, 1)
    xi = np.array([0.0, 0.3, 1.0])
    out = thesis_force_N(delta, xi, K, DELTA_MAX)
    assert out.shape == (7, 3)
    for i, j in np.ndindex(out.shape):
        assert out[i, j] == thesis_force_N(float(delta[i, 0]), float(xi[j]), K, DELTA_MAX)
    assert np.all(out >= 0)
    with pytest.raises(ValueError, match="xi"):
        thesis_force_N(0.05, 1.2, K, DELTA_MAX)
    with pytest.raises(ValueError, match="k_N_m"):
        thesis_force_N(0.05, 0.5, -1.0, DELTA_MAX)


# ---- geometry, eq. 3.4–3.5 ------------------------------------------------------------

def test_pitch_angle_inverts_eq_3_9():
    delta = np.array([0.0, 0.01, 0.037, 0.09])
    a = pitch_angle_rad(delta, N_HALF, D_COIL, ALPHA_I)
    assert a[0] == pytest.approx(ALPHA_I, rel=1e-12)
    back = np.pi * N_HALF * D_COIL / np.cos(ALPHA_I) * (np.sin(a) - np.sin(ALPHA_I))  # eq. 3.9
    np.testing.assert_allclose(back, delta, rtol=1e-12, atol=1e-15)
    assert np.all(np.diff(a) > 0)


def test_pitch_angle_clipped_when_straightened():
    """Stretch beyond the straight wire (pi n D = 0.209 m) clips at 90 deg, without warnings."""
    a = pitch_angle_rad(np.array([0.5, 5.0, -5.0]), N_HALF, D_COIL, ALPHA_I)
    np.testing.assert_allclose(a, [np.pi / 2, np.pi / 2, -np.pi / 2])


def test_shear_strain_small_angle_limit():
    """alpha_i = 0, small delta: gamma = d delta / (pi n D^2) (eq. 3.4–3.5 linearised by hand)."""
    delta = 1e-4
    gamma = shear_strain(delta, D_WIRE, D_COIL, N_HALF, 0.0, NU)
    assert gamma == pytest.approx(D_WIRE * delta / (np.pi * N_HALF * D_COIL**2), rel=1e-6)
    assert shear_strain(0.0, *GEOM, NU) == 0.0


# ---- Cho austenite, eq. 3.1 --------------------------------------------------------

def test_austenite_matches_eq_3_1_as_printed():
    """Implementation (pi d^3 G_A gamma / 8D) against eq. 3.1 first line written out."""
    delta = np.array([0.0, 0.005, 0.03, 0.06, 0.09, 0.15])
    a = np.arcsin(delta * np.cos(ALPHA_I) / (np.pi * N_HALF * D_COIL) + np.sin(ALPHA_I))  # eq. 3.5
    factor = np.cos(ALPHA_I) ** 3 / (np.cos(a) ** 2 * (np.cos(a) ** 2 + np.sin(a) ** 2 / (1 + NU)))
    eq_3_1 = G_A * D_WIRE**4 / (8 * D_COIL**3 * N_HALF) * factor * delta
    np.testing.assert_allclose(austenite(delta), eq_3_1, rtol=1e-12, atol=1e-15)


def test_martensite_matches_eq_3_1_when_fully_detwinned():
    """Beyond tau_Mf + residual strain (xi = 1): eq. 3.1 second line written out."""
    delta = np.array([0.08, 0.1, 0.12])
    a = np.arcsin(delta * np.cos(ALPHA_I) / (np.pi * N_HALF * D_COIL) + np.sin(ALPHA_I))
    factor = np.cos(ALPHA_I) ** 3 / (np.cos(a) ** 2 * (np.cos(a) ** 2 + np.sin(a) ** 2 / (1 + NU)))
    eq_3_1 = G_M * D_WIRE**4 / (8 * D_COIL**3 * N_HALF) * factor * delta - np.pi * D_WIRE**3 * G_M * GAMMA_L / (8 * D_COIL)
    assert np.all(shear_strain(delta, *GEOM, NU) > TAU_F / G_M + GAMMA_L)
    np.testing.assert_allclose(martensite(delta), eq_3_1, rtol=1e-12)


def test_austenite_small_angle_spring_rate():
    """Small pitch: F_A = G_A d^4 / (8 D^3 n) delta (hand-derived from eq. 3.1); for coil 2
    per half that rate is 18.26e9 (0.391e-3)^4 / (8 (1.961e-3)^3 34) = 208.1 N/m."""
    rate = G_A * D_WIRE**4 / (8 * D_COIL**3 * N_HALF)
    assert rate == pytest.approx(208.1, abs=0.1)
    delta = np.array([1e-5, 1e-4, 1e-3])
    F = cho_austenite_force_N(delta, D_WIRE, D_COIL, N_HALF, 0.0, G_A, NU)
    np.testing.assert_allclose(F, rate * delta, rtol=1e-4)


def test_austenite_stiffens_at_large_pitch():
    """The geometric factor of eq. 3.1 grows with alpha_f: secant stiffness at 90 mm exceeds
    the small-angle rate (why Cho over-predicts the measured 256.54 N/m per coil, docs/model.md §3.3)."""
    rate = G_A * D_WIRE**4 / (8 * D_COIL**3 * N_HALF) * np.cos(ALPHA_I) ** 3
    F = austenite(0.09)
    assert F / 0.09 > 1.05 * rate
    assert np.all(np.diff(austenite(np.linspace(0, 0.09, 50))) > 0)


# ---- Cho martensite, eq. 3.1–3.3 ----------------------------------------------------

def test_detwinned_fraction_orientation_eq_3_2():
    tau = np.array([0.0, TAU_S, 0.5 * (TAU_S + TAU_F), TAU_F, 2 * TAU_F])
    np.testing.assert_allclose(detwinned_fraction(tau, TAU_S, TAU_F), [0, 0, 0.5, 1, 1], atol=1e-15)
    fine = detwinned_fraction(np.linspace(TAU_S, TAU_F, 101), TAU_S, TAU_F)
    assert np.all(np.diff(fine) > 0)


def test_martensite_stress_hand_points():
    """Implicit eq. 3.2–3.3, inverted by hand: xi_d(tau) gives gamma = tau/G_M + gamma_L xi_d.
    Mid-plateau: tau = 93.2 MPa, xi_d = 1/2 at gamma = 93.2e6/6.98e9 + 0.025.
    xi_d = 1/4 where the cosine is -1/2: tau = tau_f + (tau_s - tau_f) 2/3."""
    tau_mid = 0.5 * (TAU_S + TAU_F)
    tau_q = TAU_F + (TAU_S - TAU_F) * 2 / 3
    gamma = np.array([tau_mid / G_M + 0.5 * GAMMA_L, tau_q / G_M + 0.25 * GAMMA_L])
    tau, xi_d = martensite_stress_Pa(gamma, G_M, GAMMA_L, TAU_S, TAU_F)
    np.testing.assert_allclose(tau, [tau_mid, tau_q], rtol=1e-12)
    np.testing.assert_allclose(xi_d, [0.5, 0.25], rtol=1e-12)


def test_martensite_curve_elastic_plateau_elastic():
    delta = np.linspace(0.0, 0.12, 4001)
    gamma = shear_strain(delta, *GEOM, NU)
    F = martensite(delta)
    elastic = austenite(delta, G=G_M)  # G_M line of eq. 3.1 without the detwinning term
    before = G_M * gamma < TAU_S
    after = gamma > TAU_F / G_M + GAMMA_L
    during = ~before & ~after
    assert before.any() and during.any() and after.any()
    # equal to the G_M elastic line before detwinning starts
    np.testing.assert_allclose(F[before], elastic[before], rtol=1e-12)
    # after detwinning: elastic line shifted by the residual strain, pi d^3 G_M (gamma - gamma_L)/(8D)
    np.testing.assert_allclose(F[after], stress_to_force(G_M * (gamma[after] - GAMMA_L)), rtol=1e-9)
    # plateau: force stays between the critical-stress forces while the strain grows ~6x
    F_s, F_f = stress_to_force(TAU_S), stress_to_force(TAU_F)
    assert np.all(F[during] >= F_s * (1 - 1e-9)) and np.all(F[during] <= F_f * (1 + 1e-9))
    span = gamma[during][-1] / gamma[during][0]
    assert span > 5
    # mean plateau slope far below the elastic slope
    d_gamma = gamma[during][-1] - gamma[during][0]
    assert (F[during][-1] - F[during][0]) / stress_to_force(G_M * d_gamma) < 0.2
    # monotone non-decreasing and continuous (no jump larger than the elastic step)
    steps = np.diff(F)
    assert np.all(steps >= -1e-12)
    assert steps.max() <= 1.01 * np.diff(elastic).max()


def test_martensite_without_residual_strain_is_the_elastic_line():
    """gamma_L = 0: eq. 3.1 second line reduces to the first line with G_M."""
    delta = np.linspace(0.0, 0.12, 301)
    np.testing.assert_allclose(martensite(delta, gamma_L=0.0), austenite(delta, G=G_M), rtol=1e-12)


def test_martensite_below_austenite():
    delta = np.linspace(1e-3, 0.1, 100)
    assert np.all(martensite(delta) < austenite(delta))


def test_cho_vectorised_equals_scalar():
    delta = np.array([[0.0, 0.01, 0.03], [0.05, 0.08, 0.1]])
    n = np.array([30.0, 34.0, 40.0])  # broadcast a parameter too
    FM = cho_martensite_force_N(delta, D_WIRE, D_COIL, n, ALPHA_I, G_M, NU, GAMMA_L, TAU_S, TAU_F)
    FA = cho_austenite_force_N(delta, D_WIRE, D_COIL, n, ALPHA_I, G_A, NU)
    assert FM.shape == FA.shape == (2, 3)
    for i, j in np.ndindex(FM.shape):
        d_, n_ = float(delta[i, j]), float(n[j])
        assert FM[i, j] == pytest.approx(
            cho_martensite_force_N(d_, D_WIRE, D_COIL, n_, ALPHA_I, G_M, NU, GAMMA_L, TAU_S, TAU_F), rel=1e-14)
        assert FA[i, j] == pytest.approx(cho_austenite_force_N(d_, D_WIRE, D_COIL, n_, ALPHA_I, G_A, NU), rel=1e-14)


@pytest.mark.parametrize(
    "which, override, name",
    [
        ("A", dict(d_m=0.0), "d_m"),
        ("A", dict(D_m=-1.0), "D_m"),
        ("A", dict(n=0), "n"),
        ("A", dict(alpha_i_rad=-0.1), "alpha_i_rad"),
        ("A", dict(G_A_Pa=np.nan), "G_A_Pa"),
        ("M", dict(tau_Mf_cr_Pa=70e6), "tau_Mf_cr_Pa"),
        ("M", dict(gamma_L=-0.01), "gamma_L"),
        ("M", dict(G_M_Pa=0.0), "G_M_Pa"),
    ],
)
def test_cho_rejects_bad_input(which, override, name):
    args = dict(delta_m=0.05, d_m=D_WIRE, D_m=D_COIL, n=N_HALF, alpha_i_rad=ALPHA_I, nu=NU)
    if which == "A":
        args.update(G_A_Pa=G_A)
        fn = cho_austenite_force_N
    else:
        args.update(G_M_Pa=G_M, gamma_L=GAMMA_L, tau_Ms_cr_Pa=TAU_S, tau_Mf_cr_Pa=TAU_F)
        fn = cho_martensite_force_N
    args.update(override)
    with pytest.raises(ValueError, match=name):
        fn(**args)


# ---- two-state mix and doubled-back coil (docs/model.md §3.3) ----------------------

def test_two_state_force():
    """F = max(0, xi k delta + (1 - xi) F_M) with the measured austenite line k delta
    (k = 256.54 N/m: 12.827 N at 50 mm), by hand."""
    assert two_state_force_N(0.05, 1.0, K, 2.0) == pytest.approx(12.827, abs=1e-12)
    assert two_state_force_N(0.05, 0.0, K, 2.0) == 2.0
    assert two_state_force_N(0.05, 0.25, K, 2.0) == pytest.approx(0.25 * 12.827 + 0.75 * 2.0, abs=1e-12)
    assert two_state_force_N(-0.02, 0.5, K, 1.0) == 0.0  # -2.5654 + 0.5 N: clamp, a tendon cannot push
    out = two_state_force_N(0.05, np.array([0.0, 0.5, 1.0]), K, 2.0)
    np.testing.assert_allclose(out, [2.0, 7.4135, 12.827], rtol=1e-12)
    with pytest.raises(ValueError, match="xi"):
        two_state_force_N(0.05, -0.1, K, 2.0)
    with pytest.raises(ValueError, match="k_N_m"):
        two_state_force_N(0.05, 0.5, 0.0, 2.0)


@pytest.mark.parametrize("preset", ["thesis", "default"])
def test_array_forms_are_the_law_the_env_runs(preset):
    """The array forms wrap the compiled leaves of the simulator's force law: bit for bit
    the force of ``system.tendon_force`` (thesis law on `thesis`, two-state law with the
    tabulated martensite curve F_M = F(delta, xi = 0) on `default`)."""
    from sma_grip_env import system as S
    from sma_grip_env.params import PRESETS

    model = S.build_model(PRESETS[preset].params)
    fo = model.force
    delta = np.linspace(0.0, 0.12, 61)[:, None]
    xi = np.array([0.0, 0.3, 0.77, 1.0])
    F_env = S.tendon_force(delta, xi, model)[0]
    if preset == "thesis":
        F = thesis_force_N(delta, xi, fo.k_N_m, fo.delta_max_m)
    else:
        F = two_state_force_N(delta, xi, fo.k_N_m, S.tendon_force(delta, 0.0, model)[0])
    assert F.shape == (61, 4)
    np.testing.assert_array_equal(F, F_env)
    assert np.max(F_env[:, -1]) == pytest.approx(fo.k_N_m * 0.12, rel=1e-12)  # xi = 1: the line k delta


def test_doubled_back_coil():
    """Coil 2 (68 loops) doubled back: two 34-loop halves at the full stretch, tendon force
    = 2 x half force, i.e. twice the force of a single 34-loop coil (four times a 68-loop
    coil at small pitch, where force ~ 1/n)."""
    delta = np.array([0.001, 0.002])
    half = cho_austenite_force_N(delta, D_WIRE, D_COIL, 34, 0.0, G_A, NU)
    whole = cho_austenite_force_N(delta, D_WIRE, D_COIL, 68, 0.0, G_A, NU)
    tendon = doubled_back_force_N(half)
    np.testing.assert_allclose(tendon, 2 * half)
    np.testing.assert_allclose(tendon, 4 * whole, rtol=1e-3)
    assert doubled_back_force_N(3.5) == 7.0
