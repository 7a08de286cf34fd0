"""Validation against the thesis: the calibrated ``default`` preset against the chapter 5
integration test, the ``thesis`` preset against chapter 4, the finger against chapters 2
and 5.1.1 (docs/validation.md has every number with its error).

These tests pin the calibrated behaviour: a later change of the physics or of the preset
that breaks agreement with the experiment fails here. Thesis values are copied from the
thesis tables they cite; the acceptance bands are those of the fidelity issue (stroke,
activation and cooling time within 5 %, bias distance within 15 %, bias speed within 25 %,
tip within 3 mm, Theta within 5 %, Theta at A within 10 deg, no joint in contact). Each
experiment is simulated once per module (scene ``fast``, dt = 0.02 s: within 0.1 % of the
full scene at 0.01 s for these quantities, see docs/validation.md).
"""

import math

import numpy as np
import pytest

from sma_grip_env import calibration as cal
from sma_grip_env.params import DEFAULT
from sma_grip_env.params.presets import DEFAULT_FITTED
from sma_grip_env.physics import finger as fg

# thesis Table 5.3 and section 5.3 (1.7 A for 3 s from delta0 = 90 mm)
DELTA_M_MM = 78.9        # section 5.3: delta_M = 90 - 11.1 mm (point A)
STROKE_MM = 33.39        # Table 5.3 actuation stroke (to delta_A = 45.51 mm, point B)
BIAS_MM = 15.17          # Table 5.3 bias distance (to delta = 60.68 mm, point C)
ACTIVATION_S = 3.25      # Table 5.3 activation time
COOLING_S = 8.10         # Table 5.3 cooling time (bias motion from t = 11.10 s)
BIAS_SPEED_MM_S = 0.74   # section 5.3 maximum bias speed
TIP_MM = (8.27, 13.02)   # Table 5.3 (Q_x, Q_y)
THETA_DEG = 248.52       # Table 5.3
THETA_A_DEG = 57.0       # section 5.3: orientation at A


@pytest.fixture(scope="module")
def experiment():
    return cal.measure_experiment(DEFAULT, "fast", 0.02)


def test_point_A_initial_martensite_stretch(experiment):
    """Section 5.3: the cold coil pulls the finger to A, delta_M = 78.9 mm, at Theta = 57 deg
    (within 10 deg; pinned 55.1 deg). The coil stretch includes the tendon's: the geometric
    pull is only 8.6 mm of the 11.1 (docs/model.md §2.4)."""
    assert experiment["delta_M_mm"] == pytest.approx(DELTA_M_MM, abs=0.5)
    assert experiment["Theta_A_deg"] == pytest.approx(THETA_A_DEG, abs=10.0)
    assert experiment["Theta_A_deg"] == pytest.approx(55.14, abs=0.3)
    assert experiment["pull_A_mm"] == pytest.approx(8.63, abs=0.1)


def test_actuation_stroke_table_5_3(experiment):
    """Table 5.3 actuation stroke 33.39 mm within 5 % (pinned: 33.16 mm)."""
    assert experiment["stroke_mm"] == pytest.approx(STROKE_MM, rel=0.05)
    assert experiment["stroke_mm"] == pytest.approx(33.16, abs=0.2)
    assert experiment["delta_A_mm"] == pytest.approx(45.51, abs=1.0)  # point B


def test_bias_distance_table_5_3(experiment):
    """Table 5.3 bias distance 15.17 mm within 15 % (pinned: 15.32 mm at t = 35 s, point C)."""
    assert experiment["bias_distance_mm"] == pytest.approx(BIAS_MM, rel=0.15)
    assert experiment["bias_distance_mm"] == pytest.approx(15.32, abs=0.3)
    assert experiment["delta_C_mm"] == pytest.approx(60.68, abs=1.0)


def test_activation_time_table_5_3(experiment):
    """Table 5.3 activation time 3.25 s (closing ends 0.25 s after the current) within 5 %."""
    assert experiment["activation_time_s"] == pytest.approx(ACTIVATION_S, rel=0.05)
    assert experiment["xi_at_pulse_end"] == pytest.approx(1.0)  # fully transformed by the end of the pulse


def test_cooling_time_table_5_3(experiment):
    """Table 5.3 cooling time 8.10 s (bias motion takes off at t = 11.10 s) within 5 %; the
    cycle (activation + cooling, section 5.3: 11.35 s) follows."""
    assert experiment["cooling_time_s"] == pytest.approx(COOLING_S, rel=0.05)
    assert experiment["cycle_time_s"] == pytest.approx(11.35, rel=0.05)


def test_bias_speed_section_5_3(experiment):
    """Section 5.3 maximum bias speed 0.74 mm/s within 25 % (pinned 0.758 mm/s): the
    stress-shifted Ms starts the A->M return early under the held load while the weak
    convection of a coil makes it slow (docs/validation.md §1.3)."""
    assert experiment["bias_speed_max_mm_s"] == pytest.approx(BIAS_SPEED_MM_S, rel=0.25)
    assert experiment["bias_speed_max_mm_s"] == pytest.approx(0.758, abs=0.03)


def test_tip_pose_table_5_3(experiment):
    """Table 5.3 tip (8.27, 13.02) mm within 3 mm and Theta 248.52 deg within 5 % (pinned
    2.67 mm, 249.5 deg). With a rigid tendon the thesis's own pair (Delta_B = 44.49 mm of coil
    travel, Theta_B = 248.52 deg) needs a mean arm of 10.26 mm against the geometric 8.97 mm:
    the difference is the tendon's stretch, F_B / k_t."""
    r_mean = float(np.mean(DEFAULT.params.finger.r_m))
    thesis_arm = (90.0 - 45.51) * 1e-3 / math.radians(THETA_DEG)
    assert thesis_arm > 1.1 * r_mean
    assert experiment["tip_error_mm"] < 3.0
    assert experiment["tip_error_mm"] == pytest.approx(2.67, abs=0.2)
    assert experiment["Theta_deg"] == pytest.approx(THETA_DEG, rel=0.05)
    # coil travel = geometric excursion + tendon stretch: 90 - delta_A = r . theta_B + F_B / k_t
    k_t = DEFAULT.params.force.k_t_N_m
    exc_B = float(np.sum(DEFAULT.params.finger.r_m * np.radians(experiment["theta_B_deg"])))
    assert (90.0 - experiment["delta_A_mm"]) * 1e-3 == pytest.approx(exc_B + experiment["force_B_N"] / k_t, abs=1e-6)


def test_joints_stay_inside_their_contact_angles(experiment):
    """Section 5.3: "the flexure joints still have some room for greater bending, which
    indicates that the end effector is held in equilibrium due to the joint stiffness rather
    than from physical contact": every joint stays below L_f,i / (H - t_i) throughout the run
    (pinned: 7.1 deg of room at the closest)."""
    assert experiment["contact_margin_deg"] > 0.0
    assert experiment["contact_margin_deg"] == pytest.approx(7.14, abs=0.3)


def test_validate_command_prints_the_comparison(tmp_path, capsys):
    """`sma-grip validate` runs the chapter 5 protocol and prints every Table 5.3 quantity with
    its band; --json and --plot write their files."""
    from sma_grip_env.cli import main

    js, png = tmp_path / "v.json", tmp_path / "v.png"
    assert main(["validate", "--scene", "fast", "--dt", "0.02", "--json", str(js), "--plot", str(png),
                 "--strict"]) == 0
    out = capsys.readouterr().out
    for key in cal.THESIS_EXPERIMENT:
        assert key in out
    assert "all quantities within their bands" in out
    import json

    data = json.loads(js.read_text())
    assert data["measured"]["stroke_mm"] == pytest.approx(33.16, abs=0.2)
    assert png.stat().st_size > 10_000
    assert main(["validate", "--plot", str(tmp_path / "missing" / "v.png")]) == 2


def test_fitted_values_in_their_ranges_and_marked_fitted():
    """Every fitted value is inside the documented plausible range and has status 'fitted'."""
    flat = DEFAULT.flat()
    ranges = {p.key: p for p in cal.FIT_PARAMETERS}
    assert set(DEFAULT_FITTED) == set(ranges)
    for key, value in DEFAULT_FITTED.items():
        p = ranges[key]
        assert p.low <= value <= p.high and flat[key] == value, key
        src = DEFAULT.sources[key]
        assert src.status == "fitted" and src.note, key


def test_finger_loop_section_5_1_1_and_2_4_2():
    """The default finger's own F-D loop (stage test timed like the integration test):
    section 5.1.1 "the finger consistently closes down at 12.71 N" (not fitted; within 5 %),
    the return branch far below the pull branch (Fig. 5.1a, "a significant drop in force")
    and, section 2.4.2, the tendon force reaching zero before the stage has returned
    (residual bending), which then relaxes slowly."""
    r = cal.finger_force_displacement(DEFAULT, pull_mm=43.79)
    pull, ret = r["phase"] == 0, r["phase"] == 2
    assert r["force_N"][pull][-1] == pytest.approx(12.71, rel=0.05)
    x = 30.0  # mm of tendon excursion, on both branches
    f_pull = np.interp(x, r["excursion_mm"][pull], r["force_N"][pull])
    f_ret = np.interp(x, r["excursion_mm"][ret][::-1], r["force_N"][ret][::-1])
    assert f_ret < 0.6 * f_pull
    slack = ret & (r["force_N"] == 0.0)
    assert slack.any() and r["stage_mm"][slack][0] > 5.0          # force zero while still bent
    rest = r["phase"] == 3
    assert 0.0 < r["excursion_mm"][rest][-1] < r["excursion_mm"][rest][0]  # residual creeps back


def test_table_4_3_thesis_integrated_dynamic():
    """Table 4.3 "SMA integrated dynamic" (thesis preset, 2 A for 8 s): thesis F = 13.32 N,
    tip (10.25, 16.35) mm; the thesis's exact inputs are not all printed (docs/model.md §7.4), ours is
    pinned at 14.04 N, (11.55, 11.54) mm."""
    r = cal.chapter4_integrated("thesis")
    assert r["force_N"] == pytest.approx(14.04, abs=0.05)
    assert r["force_N"] == pytest.approx(13.32, rel=0.06)
    assert (r["tip_x_mm"], r["tip_y_mm"]) == pytest.approx((11.55, 11.54), abs=0.05)


def test_table_4_3_3r_dynamic():
    """Table 4.3 / section 4.1.3 "3R dynamic": the 15 N finger alone under a 15 N tendon
    moment ramped over 1 s settles at (15.26, 5.27) mm in the thesis; ours within 0.1 mm."""
    r = cal.finger_under_tendon_force("thesis", 15.0, 1.0)
    assert (r["tip_x_mm"], r["tip_y_mm"]) == pytest.approx((15.26, 5.27), abs=0.1)
    assert (r["tip_x_mm"], r["tip_y_mm"]) == pytest.approx((r["static_tip_x_mm"], r["static_tip_y_mm"]), abs=1e-6)


def test_table_2_3_displacement_tests():
    """Table 2.3: the 10 N print's measured tip (13.01, 10.43) mm at its mean close force
    8.927 N is reproduced by the elastic PRBM of the as-printed finger (Table 2.2) within
    1 mm; the 15 N print (thicker than designed) is pinned ~10 mm off (docs/validation.md)."""
    r = cal.chapter2_prints()
    a = r["10 N"]
    assert math.hypot(a["Qx_mm"] - 13.01, a["Qy_mm"] - 10.43) < 1.0
    b = r["15 N"]
    assert math.hypot(b["Qx_mm"] - 11.19, b["Qy_mm"] - 13.62) == pytest.approx(10.4, abs=0.5)
    assert a["F_to_270deg_N"] == pytest.approx(9.32, abs=0.05)


def test_eyring_dashpot_reduces_to_the_linear_sls():
    """The Eyring flow law of the flexure's Maxwell branch is the linear dashpot of the SLS
    for small over-strain (and exactly for phi = 0), and flows exponentially faster above phi."""
    tau, phi = 7.0, 0.02
    for strain in (-1e-4, 1e-5, 3e-4):
        rate, slope = fg.maxwell_rate_1(strain, tau, phi)
        assert rate == pytest.approx(strain / tau, rel=1e-3) and slope == pytest.approx(1 / tau, rel=1e-3)
    assert fg.maxwell_rate_1(0.01, tau, 0.0) == (0.01 / tau, 1 / tau)
    assert fg.maxwell_rate_1(10 * phi, tau, phi)[0] > 1000 * (10 * phi) / tau
