"""Phase kinetics (thesis eq. 4.45, Table 4.2; docs/model.md §3.2).

eq. 4.45 is written out here: xi = 1/2 (1 - cos(pi (T - As)/(Af - As))) on [As, Af], 0 below,
1 above, As = 70 C, Af = 90 C (Table 4.2, "K" there means C). The hysteretic default uses
the Flexinol HT temperatures As/Af/Ms/Mf = 88/98/72/62 C (docs/model.md §3.2).
"""

import math

import numpy as np
import pytest

from sma_grip_env.params import DEFAULT, THESIS
from sma_grip_env.params.sma import KineticsParams
from sma_grip_env.physics import kinetics

C0 = 273.15
AS, AF = 70.0 + C0, 90.0 + C0
HT = dict(As=88.0 + C0, Af=98.0 + C0, Ms=72.0 + C0, Mf=62.0 + C0)
KIN_TH = THESIS.params.kinetics
KIN_HT = DEFAULT.params.kinetics
MAX_SLOPE_HT = max(math.pi / 2 / (HT["Af"] - HT["As"]), math.pi / 2 / (HT["Ms"] - HT["Mf"]))  # 1/K


def eq_4_45(T):
    T = np.asarray(T, dtype=float)
    mid = 0.5 * (1 - np.cos(np.pi * (T - AS) / (AF - AS)))
    return np.where(T < AS, 0.0, np.where(T > AF, 1.0, mid))


def run(kin, T_seq, xi0=0.0):
    xi, out = np.asarray(xi0, dtype=float), []
    for T in T_seq:
        xi = kinetics.update_xi(xi, T, kin)
        out.append(float(xi))
    return np.array(out)


def test_presets_use_the_spec_temperatures():
    assert (KIN_TH.As_K, KIN_TH.Af_K, KIN_TH.Ms_K, KIN_TH.Mf_K) == pytest.approx((AS, AF, AF, AS), abs=1e-12)
    assert (KIN_HT.As_K, KIN_HT.Af_K, KIN_HT.Ms_K, KIN_HT.Mf_K) == pytest.approx(
        (HT["As"], HT["Af"], HT["Ms"], HT["Mf"]), abs=1e-12)
    assert not KIN_TH.hysteretic and KIN_HT.hysteretic


def test_eq_4_45_values():
    """eq. 4.45 at As, midpoint, Af and outside; and the model's equilibrium curve equals it."""
    T = np.array([300.0, AS, AS + 5, (AS + AF) / 2, AF - 5, AF, 400.0])
    expected = [0.0, 0.0, 0.5 * (1 - math.cos(math.pi / 4)), 0.5, 0.5 * (1 + math.cos(math.pi / 4)), 1.0, 1.0]
    np.testing.assert_allclose(kinetics.xi_equilibrium(T, KIN_TH), expected, atol=1e-15)
    np.testing.assert_allclose(kinetics.xi_heating(T, KIN_TH), expected, atol=1e-15)


def test_reduces_exactly_to_eq_4_45_without_hysteresis():
    """docs/model.md §3.2: with Ms = Af and Mf = As (thesis preset) the hysteretic update is eq. 4.45 for
    any history: random T sequences (heating, cooling, reversals) and random previous xi."""
    rng = np.random.default_rng(42)
    T_seq = 330.0 + np.cumsum(rng.normal(0, 3.0, 2000))
    T_seq = np.clip(T_seq, 320.0, 380.0)
    np.testing.assert_allclose(run(KIN_TH, T_seq), eq_4_45(T_seq), rtol=0, atol=1e-15)
    xi_prev = rng.uniform(0, 1, 5000)
    T = rng.uniform(330.0, 375.0, 5000)
    np.testing.assert_allclose(kinetics.update_xi(xi_prev, T, KIN_TH), eq_4_45(T), rtol=0, atol=1e-15)


def test_major_loop_of_the_hysteretic_model():
    """Heating from martensite follows the heating curve (As -> Af); cooling from austenite
    keeps xi = 1 down to Ms and then follows the cooling curve (Ms -> Mf) — same cosine shape."""
    up = np.linspace(330.0, 380.0, 501)
    xi_up = run(KIN_HT, up)
    s = np.clip((up - HT["As"]) / (HT["Af"] - HT["As"]), 0, 1)
    np.testing.assert_allclose(xi_up, 0.5 * (1 - np.cos(np.pi * s)), atol=1e-14)
    down = up[::-1]
    xi_down = run(KIN_HT, down, xi0=1.0)
    s = np.clip((down - HT["Mf"]) / (HT["Ms"] - HT["Mf"]), 0, 1)
    np.testing.assert_allclose(xi_down, 0.5 * (1 - np.cos(np.pi * s)), atol=1e-14)
    # at 80 C the two branches differ: martensite on heating, austenite on cooling
    k = np.argmin(np.abs(up - (80 + C0)))
    assert xi_up[k] == 0.0 and xi_down[::-1][k] == 1.0


def test_reversal_inside_the_loop_keeps_xi_constant():
    """Continuity at a reversal: heat to 93 C (xi = 1/2 on the heating curve), then cool; xi
    stays exactly 1/2 until the cooling curve reaches 1/2 at (Ms + Mf)/2 = 67 C, then
    decreases. Reheating from 75 C keeps it at 1/2 until 93 C again."""
    T_mid_h = (HT["As"] + HT["Af"]) / 2
    T_mid_c = (HT["Ms"] + HT["Mf"]) / 2
    up = np.linspace(330.0, T_mid_h, 200)
    xi = run(KIN_HT, up)
    assert xi[-1] == pytest.approx(0.5, abs=1e-14)
    down = np.linspace(T_mid_h, T_mid_c + 1e-6, 300)
    xi_down = run(KIN_HT, down, xi0=xi[-1])
    assert np.all(xi_down == xi[-1])
    further = run(KIN_HT, np.linspace(T_mid_c, 330.0, 50), xi0=xi[-1])
    assert np.all(np.diff(further) <= 0) and further[-1] == 0.0
    # reheating inside the loop after a partial cool
    re = run(KIN_HT, np.linspace(75 + C0, T_mid_h, 100), xi0=0.5)
    assert np.all(re == 0.5)


def test_no_jump_for_small_temperature_changes():
    """Lipschitz continuity in T: |dxi| <= max slope x |dT| for every step of random
    histories (max slope pi/2 / 10 K for the HT alloy), including all reversals."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        dT = rng.normal(0, 0.7, 800)
        T = np.clip(350.0 + np.cumsum(dT), 320.0, 390.0)
        xi = run(KIN_HT, T, xi0=0.0)
        dxi = np.abs(np.diff(xi))
        assert np.all(dxi <= MAX_SLOPE_HT * np.abs(np.diff(T)) * (1 + 1e-9) + 1e-15)
        assert np.all((xi >= 0.0) & (xi <= 1.0))


@pytest.mark.parametrize("T_mean", [92 + C0, 95 + C0, 70 + C0, 66 + C0])
def test_pwm_oscillation_does_not_chatter(T_mean):
    """docs/model.md §3.2: T flipping by +-0.5 K every step (PWM) inside a transformation band changes
    xi only on the first excursion and never again (rate-independent play operator)."""
    T_seq = T_mean + 0.5 * (-1.0) ** np.arange(400)
    # arrive on the heating branch (from cold) for the heating-band means, from hot otherwise
    xi0 = 0.0 if T_mean > 80 + C0 else 1.0
    xi = run(KIN_HT, T_seq, xi0=xi0)
    assert np.all(xi[2:] == xi[1])
    assert 0.0 < xi[1] < 1.0


def test_pwm_on_a_ramp_is_monotone():
    """A slow heating ramp (0.05 K/step) with +-0.5 K PWM ripple: xi never decreases; on a
    cooling ramp it never increases — no chatter."""
    n = np.arange(1200)
    ripple = 0.5 * (-1.0) ** n
    heat = run(KIN_HT, 80 + C0 + 0.05 * n + ripple)
    assert np.all(np.diff(heat) >= 0) and heat[-1] == 1.0 and heat[0] == 0.0
    cool = run(KIN_HT, 110 + C0 - 0.05 * n + ripple, xi0=1.0)
    assert np.all(np.diff(cool) <= 0) and cool[-1] == 0.0


def test_xi_stays_in_unit_interval():
    rng = np.random.default_rng(3)
    for kin in (KIN_TH, KIN_HT):
        xi = kinetics.update_xi(rng.uniform(0, 1, 10000), rng.uniform(250, 450, 10000), kin)
        assert np.all((xi >= 0) & (xi <= 1))


def test_slope_matches_finite_difference():
    """cosine_curve_slope = d/dT of eq. 4.45 (used by the enthalpy solver and the reference)."""
    T = np.linspace(AS + 0.1, AF - 0.1, 50)
    fd = (eq_4_45(T + 1e-6) - eq_4_45(T - 1e-6)) / 2e-6
    np.testing.assert_allclose(kinetics.cosine_curve_slope(T, AS, AF), fd, rtol=1e-6)
    np.testing.assert_array_equal(kinetics.cosine_curve_slope(np.array([300.0, 400.0]), AS, AF), 0.0)


def test_custom_temperatures_are_respected():
    """A KineticsParams built here (not a preset) with a narrow loop."""
    kin = KineticsParams(As_K=350.0, Af_K=360.0, Ms_K=355.0, Mf_K=345.0)
    assert float(kinetics.update_xi(0.0, 355.0, kin)) == pytest.approx(0.5)
    assert float(kinetics.update_xi(1.0, 350.0, kin)) == pytest.approx(0.5)
    assert float(kinetics.update_xi(0.3, 352.0, kin)) == 0.3


def test_compiled_curve_is_eq_4_45_bit_for_bit_inside_and_outside_the_band():
    """``cosine_curve_1`` returns 0 and 1 outside its band without evaluating the cosine:
    those must be the values eq. 4.45's formula gives there (0.5 (1 - cos 0) = 0, 0.5 (1 -
    cos pi) = 1, exactly), and inside the band the formula's value, to the last bit."""
    rng = np.random.default_rng(11)
    n = 0
    for start, width in zip(rng.uniform(250.0, 400.0, 50), rng.uniform(0.5, 60.0, 50)):
        finish = start + width
        for T in np.concatenate([rng.uniform(start - 80.0, finish + 80.0, 40), [start, finish, start - 1e-9]]):
            s = min(max((T - start) / (finish - start), 0.0), 1.0)
            want = 0.5 * (1.0 - math.cos(math.pi * s))
            got = kinetics.cosine_curve_1(float(T), float(start), float(finish))
            assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), (T, start, finish)
            n += s in (0.0, 1.0)
    assert n > 500   # the clipped branch was exercised


def test_update_with_curves_and_slope_from_them():
    """``update_xi_curves_1`` / ``branch_slope_from_1`` (the enthalpy solve's Newton iteration
    takes the slope from the curves the update computed at the same T) against eq. 4.45 written
    out here: xi = clip(xi_prev, xi_h(T), xi_c(T)) with xi = (1 - cos(pi s)) / 2 on each band, and
    the slope of the branch in effect a central difference of that curve (0 inside the loop) —
    on every branch: heating, cooling, inside the loop, outside the bands."""
    from sma_grip_env.physics import kinetics as kn

    As, Af, Ms, Mf = 340.0, 360.0, 345.0, 325.0

    def curve(T, lo, hi):
        return 0.5 * (1.0 - math.cos(math.pi * min(max((T - lo) / (hi - lo), 0.0), 1.0)))

    n = 0
    for T in np.linspace(300.0, 400.0, 401) + 0.0123:   # off the band edges (kinks)
        for xi_prev in (0.0, 0.1, 0.5, 0.93, 1.0):
            x, xh, xc = kn.update_xi_curves_1(xi_prev, T, As, Af, Ms, Mf)
            assert xh == pytest.approx(curve(T, As, Af), abs=1e-15)
            assert xc == pytest.approx(curve(T, Mf, Ms), abs=1e-15)
            assert x == pytest.approx(min(max(xi_prev, xh), xc), abs=0.0)
            if xh > xi_prev:
                ref = (curve(T + 1e-5, As, Af) - curve(T - 1e-5, As, Af)) / 2e-5
            elif xc < xi_prev:
                ref = (curve(T + 1e-5, Mf, Ms) - curve(T - 1e-5, Mf, Ms)) / 2e-5
            else:
                ref = 0.0
            s = kn.branch_slope_from_1(T, xi_prev, xh, xc, As, Af, Ms, Mf)
            assert s == pytest.approx(ref, rel=1e-6, abs=1e-9)
            assert s == kn.branch_slope_1(T, xi_prev, As, Af, Ms, Mf)
            n += s != 0.0
    assert n > 100  # the slopes were not all the trivial zero
