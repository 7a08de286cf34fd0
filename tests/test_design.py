"""Flexure design (thesis section 2.3, eq. 5.1, 5.3) and Cho coil design (section 3.1.2).

Expected values are the thesis's printed numbers (Tables 2.1, 5.1, 3.1, eq. 3.13–3.16),
docs/model.md §4.1 / §4.2, or hand-derived expressions written out here.
"""

import numpy as np
import pytest

from sma_grip_env.design import (
    PRINTED_ANGLES_DEG,
    TABLE_5_1_ANGLES_DEG,
    coil_diameter_for_force_m,
    design_coil,
    design_flexures,
    flexure_stress_Pa,
    required_force_and_stress,
)
from sma_grip_env.physics.coil import cho_austenite_force_N, cho_martensite_force_N

MM = 1e-3
E_TPU = 78.7e6  # Pa, TPU 95A flexural modulus (thesis section 2.3)
PRINTED = np.radians([86.66, 106.68, 76.66])  # docs/model.md §4.1 design angles

# Thesis Table 2.1 (H = 10 mm, w = 15 mm, H_r = 9 mm, offset 0: docs/model.md §4.1)
TABLE_2_1 = {
    10.0: (1.8807, (12.281, 15.118, 10.863)),
    15.0: (2.1208, (11.918, 14.670, 10.542)),
}
# Thesis Table 5.1 (F = 13 N, H = 11 mm, w = 18 mm; H_r = 10 mm, offset 0.5 mm: docs/model.md §4.1)
T51_T_MM = np.array([2.088747, 2.084393, 2.091766])
T51_LF_MM = np.array([13.978551, 17.100158, 12.418647])
# Unrounded design angles: eq. 5.1 inverted on the Table 5.1 values.
RECOVERED = (T51_LF_MM - 0.5) / (11.0 - T51_T_MM)


def chapter2(force_N, angles=PRINTED, **kw):
    return design_flexures(force_N, 10 * MM, 15 * MM, 9 * MM, angles, E_Pa=E_TPU, **kw)


def chapter5(angles=PRINTED, **kw):
    return design_flexures(13.0, 11 * MM, 18 * MM, 10 * MM, angles, E_Pa=E_TPU, offset_m=0.5 * MM, **kw)


def test_constants_match_spec_and_table_5_1():
    assert PRINTED_ANGLES_DEG == (86.66, 106.68, 76.66)
    np.testing.assert_allclose(TABLE_5_1_ANGLES_DEG, np.degrees(RECOVERED), atol=1e-6)
    assert abs(sum(TABLE_5_1_ANGLES_DEG) - 270.0) < 1e-4  # design orientation Theta = 270 deg


@pytest.mark.parametrize("force_N", sorted(TABLE_2_1))
def test_table_2_1_all_printed_digits_with_unrounded_angles(force_N):
    """Table 2.1, both designs, to every printed digit (t: 4 decimals, L_f: 3 decimals)."""
    t_mm, lf_mm = TABLE_2_1[force_N]
    d = chapter2(force_N, RECOVERED)
    assert [round(t / MM, 4) for t in d.t_m] == [t_mm] * 3
    assert [round(lf / MM, 3) for lf in d.Lf_m] == list(lf_mm)


@pytest.mark.parametrize("force_N", sorted(TABLE_2_1))
def test_table_2_1_with_printed_angles(force_N):
    """t does not depend on theta for offset 0 (all printed digits); L_f is limited by the
    0.01 deg rounding of the printed angles: (H - t) * 0.005 deg = 7e-4 mm."""
    t_mm, lf_mm = TABLE_2_1[force_N]
    d = chapter2(force_N)
    assert [round(t / MM, 4) for t in d.t_m] == [t_mm] * 3
    np.testing.assert_allclose(np.array(d.Lf_m) / MM, lf_mm, rtol=0, atol=1.0e-3)


def test_table_5_1_with_printed_angles():
    """Table 5.1: t within 2e-4 mm (achieved: ~1e-6 mm). L_f within 8e-4 mm, the bound set by
    the 0.01 deg rounding of the angles ((H - t) * 0.005 deg = 7.8e-4 mm; achieved 3e-4 mm)."""
    d = chapter5()
    np.testing.assert_allclose(np.array(d.t_m) / MM, T51_T_MM, rtol=0, atol=2e-4)
    np.testing.assert_allclose(np.array(d.t_m) / MM, T51_T_MM, rtol=0, atol=5e-6)
    np.testing.assert_allclose(np.array(d.Lf_m) / MM, T51_LF_MM, rtol=0, atol=8e-4)


def test_table_5_1_with_unrounded_angles():
    """Table 5.1 to ~1e-6 mm. (L_f follows from t here since the angles come from eq. 5.1;
    the t agreement is the informative part.)"""
    d = chapter5(RECOVERED)
    np.testing.assert_allclose(np.array(d.t_m) / MM, T51_T_MM, rtol=0, atol=2e-6)
    np.testing.assert_allclose(np.array(d.Lf_m) / MM, T51_LF_MM, rtol=0, atol=2e-6)


def test_per_joint_moment_arm_misses_table_5_1():
    """The variant M_i = F (H_r - t_i/2) does not reproduce Table 5.1 (t_2 off by > 2e-4 mm)."""
    d = chapter5(RECOVERED, moment_arm="per_joint")
    err = np.abs(np.array(d.t_m) / MM - T51_T_MM)
    assert err[1] > 2e-4
    assert err[2] < 2e-6  # joint 3 uses its own thickness in both variants


def test_fixed_point_satisfies_the_design_equations():
    """Converged design satisfies eq. 2.48 with tau_i = F (H_r - t_3/2) and eq. 5.1."""
    d = chapter5()
    t, lf = np.array(d.t_m), np.array(d.Lf_m)
    M = 13.0 * (10 * MM - t[2] / 2)
    np.testing.assert_allclose(E_TPU * 18 * MM * t**3 / (12 * lf) * PRINTED, M, rtol=1e-9)
    np.testing.assert_allclose(lf, (11 * MM - t) * PRINTED + 0.5 * MM, rtol=1e-12)
    assert 1 < d.iterations < 200


def test_flexure_design_batch_equals_scalar():
    forces = np.array([10.0, 13.0, 15.0])
    angles = np.stack([PRINTED, RECOVERED, PRINTED])
    batch = chapter2(forces, angles)
    for k in range(3):
        one = chapter2(float(forces[k]), angles[k])
        # a batch iterates until its slowest element converges: equal within tol_m = 1e-12 m
        np.testing.assert_allclose([t[k] for t in batch.t_m], one.t_m, rtol=0, atol=2e-12)
        np.testing.assert_allclose([lf[k] for lf in batch.Lf_m], one.Lf_m, rtol=0, atol=1e-11)
        assert isinstance(one.t_m[0], float)
    assert batch.t_m[0].shape == (3,)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(force_N=0.0), "force_N"),
        (dict(force_N=-1.0), "force_N"),
        (dict(H_m=np.nan), "H_m"),
        (dict(w_m=0.0), "w_m"),
        (dict(Hr_m=-1e-3), "Hr_m"),
        (dict(angles_rad=np.array([1.5, 0.0, 1.3])), "angles_rad"),
        (dict(angles_rad=np.array([1.5, np.nan, 1.3])), "angles_rad"),
        (dict(angles_rad=np.array([1.5, 1.3])), "angles_rad"),
        (dict(E_Pa=0.0), "E_Pa"),
        (dict(offset_m=-1e-3), "offset_m"),
        (dict(max_iter=0), "max_iter"),
        (dict(max_iter=2), "max_iter"),  # does not converge to 1e-12 m in 2 iterations
        (dict(moment_arm="mean"), "moment_arm"),
        # joint 1 with a tiny angle and a long offset: t_1/2 > H_r at the fixed point
        (dict(Hr_m=1e-3, angles_rad=np.array([1e-3, 1.5, 1.5]), offset_m=10e-3), "Hr_m"),
    ],
)
def test_flexure_design_rejects_bad_input(kwargs, name):
    args = dict(force_N=10.0, H_m=10 * MM, w_m=15 * MM, Hr_m=9 * MM, angles_rad=PRINTED)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        design_flexures(**args)


def test_flexure_stress_eq_5_3():
    """eq. 5.3 against eq. 5.2 written out: sigma = M y / I, M = F (H_r - t/2), y = t/2, I = w t^3/12.
    Table 2.1 design 2: 10.59 MPa (above the 8.6 MPa TPU yield stress, section 5.1)."""
    F, t, w, Hr = 15.0, 2.1208 * MM, 15 * MM, 9 * MM
    expected = F * (Hr - t / 2) * (t / 2) / (w * t**3 / 12)
    assert flexure_stress_Pa(F, t, w, Hr) == pytest.approx(expected, rel=1e-12)
    assert flexure_stress_Pa(F, t, w, Hr) == pytest.approx(10.59e6, rel=1e-3)
    out = flexure_stress_Pa(np.array([10.0, 15.0]), np.array([1.8807, 2.1208]) * MM, w, Hr)
    assert out.shape == (2,) and out[1] == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="t_m"):
        flexure_stress_Pa(F, 0.0, w, Hr)


# ---- Cho coil design, section 3.1.2 -------------------------------------------------
# docs/model.md §4.2 worked example: Table 3.1 (d = 381 um), D = 1.961 mm, alpha_i = 0.1 deg,
# F_A = 7.5 N, F_M = 2.5 N per half (xi = 1), 37 mm stroke.
D_COIL, D_WIRE, ALPHA_I = 1.961 * MM, 381e-6, np.radians(0.1)
G_A, G_M, NU, GAMMA_L = 18.26e9, 6.98e9, 0.33, 0.05  # Table 3.1


def spec_coil(**kw):
    args = dict(F_A_N=7.5, F_M_N=2.5, stroke_m=37 * MM, d_m=D_WIRE, D_m=D_COIL, alpha_i_rad=ALPHA_I)
    args.update(kw)
    return design_coil(**args)


def test_coil_design_spec_example_eq_3_15_3_16():
    c = spec_coil()
    assert np.degrees(c.alpha_Af_rad) == pytest.approx(10.6, abs=0.15)  # thesis 10.7
    assert np.degrees(c.alpha_Mf_rad) == pytest.approx(21.0, abs=0.15)  # thesis 21.1
    assert np.degrees(c.alpha_Af_rad) == pytest.approx(10.7, abs=0.1)
    assert np.degrees(c.alpha_Mf_rad) == pytest.approx(21.1, abs=0.1)
    assert c.n_loops == pytest.approx(34.4, abs=0.05)
    assert c.n_loops_rounded == 34 and isinstance(c.n_loops_rounded, int)
    assert c.trained_length_unrounded_m == pytest.approx(13.5 * MM, abs=0.1 * MM)
    # eq. 3.12 by hand with n = 34: 34 (pi 1.961 mm tan 0.1 deg + 0.381 mm) = 13.3196 mm
    assert c.trained_length_m == pytest.approx(13.3196 * MM, abs=1e-4 * MM)


def test_coil_design_end_points_on_the_force_laws():
    """At the design loop count, the eq. 3.1 force laws (physics) give F_A = 7.5 N at the
    austenite end and F_M = 2.5 N at the martensite end (fully detwinned there, since
    tau_M > tau_Mf), with the stroke of eq. 3.10 equal to 37 mm."""
    c = spec_coil()
    n = c.n_loops
    delta = np.pi * n * D_COIL / np.cos(ALPHA_I) * (np.sin([c.alpha_Af_rad, c.alpha_Mf_rad]) - np.sin(ALPHA_I))  # eq. 3.9
    assert delta[1] - delta[0] == pytest.approx(37 * MM, rel=1e-12)  # eq. 3.10
    assert cho_austenite_force_N(delta[0], D_WIRE, D_COIL, n, ALPHA_I, G_A, NU) == pytest.approx(7.5, rel=1e-9)
    F_M = cho_martensite_force_N(delta[1], D_WIRE, D_COIL, n, ALPHA_I, G_M, NU, GAMMA_L, 72.4e6, 114e6)
    assert F_M == pytest.approx(2.5, rel=1e-9)


def test_eq_3_16_as_printed_is_a_typo_but_rounds_the_same():
    """eq. 3.16 prints cos(10.7 deg) where eq. 3.11 has cos(alpha_i): n = 33.85 instead of
    34.45 with the printed angles; both round to 34."""
    a_A, a_M = np.radians([10.7, 21.1])
    literal = np.cos(a_A) * 37 * MM / (np.pi * D_COIL * (np.sin(a_M) - np.sin(a_A)))
    eq_3_11 = np.cos(ALPHA_I) * 37 * MM / (np.pi * D_COIL * (np.sin(a_M) - np.sin(a_A)))
    assert literal == pytest.approx(33.85, abs=0.01) and eq_3_11 == pytest.approx(34.45, abs=0.01)
    assert spec_coil().n_loops == pytest.approx(eq_3_11, abs=0.1)


def test_coil_design_batch_equals_scalar():
    F_A = np.array([[7.5, 8.0], [9.0, 7.0]])
    batch = spec_coil(F_A_N=F_A)
    assert batch.n_loops.shape == (2, 2) and batch.n_loops_rounded.dtype.kind == "i"
    for idx in np.ndindex(F_A.shape):
        one = spec_coil(F_A_N=float(F_A[idx]))
        assert batch.alpha_Af_rad[idx] == one.alpha_Af_rad
        assert batch.n_loops[idx] == one.n_loops
        assert batch.trained_length_m[idx] == one.trained_length_m


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(F_M_N=7.5), "F_M_N"),  # F_M >= F_A
        (dict(F_M_N=9.0), "F_M_N"),
        (dict(F_M_N=-1.0), "F_M_N"),
        (dict(F_A_N=0.0), "F_A_N"),
        (dict(stroke_m=0.0), "stroke_m"),
        (dict(stroke_m=1e-5), "stroke_m"),  # n < 0.5 loop
        (dict(d_m=-1e-4), "d_m"),
        (dict(D_m=300e-6), "D_m"),  # D <= d
        (dict(alpha_i_rad=-0.01), "alpha_i_rad"),
        (dict(xi_detwinned=1.5), "xi_detwinned"),
        (dict(nu=np.nan), "nu"),
        (dict(F_M_N=0.1, xi_detwinned=0.0, G_M_Pa=30e9), "alpha"),  # stiffer martensite: no stroke
    ],
)
def test_coil_design_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        spec_coil(**kwargs)


def test_coil_design_no_root():
    """F_M = 0 with xi = 0 sits exactly at alpha_i: eq. 3.8 has no root above alpha_i."""
    with pytest.raises(ValueError, match="no root"):
        spec_coil(F_M_N=0.0, xi_detwinned=0.0)


def test_required_force_and_stress_eq_3_13():
    assert required_force_and_stress(15.0, 5.0) == (15.0, 183e6)  # eq. 3.13
    assert required_force_and_stress(5.0, 5.0) == (5.0, 114e6)  # 5/114 > 5/183
    with pytest.raises(ValueError, match="F_A_N"):
        required_force_and_stress(0.0, 5.0)


def test_coil_diameter_eq_3_7():
    """eq. 3.7 by hand: pi 183e6 (381e-6)^3 / (8 7.5) = 0.529937 mm (vectorised, checked)."""
    assert coil_diameter_for_force_m(7.5, 183e6, 381e-6) == pytest.approx(0.529937 * MM, rel=1e-6)
    out = coil_diameter_for_force_m(np.array([7.5, 15.0]), 183e6, 381e-6)
    np.testing.assert_allclose(out, [0.529937 * MM, 0.2649687 * MM], rtol=1e-6)
    with pytest.raises(ValueError, match="F_r_N"):
        coil_diameter_for_force_m(0.0, 183e6, 381e-6)
