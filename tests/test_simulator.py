"""Coupled simulator: batching, fixed-step vs reference, the thesis run (section 4.3.1),
finiteness. Expected values are computed here from the thesis numbers (docs/model.md):

* thermal (Table 4.2, docs/model.md §3.1): m c = 0.27149 J/K, h A = 0.051459 W/K, R = 3.8 ohm,
  T_amb = 293.15 K, so T(t) = T_ss + (T_amb - T_ss) exp(-t hA/mc), T_ss = T_amb + i^2 R/(hA);
* force (eq. 4.47-4.48) with delta0 = delta_max = 90 mm, k = 256.54 N/m and the flexures of
  Table 2.1 (K_i = E w t^3/(12 L_f), r = H_r - t/2): at xi = 1 without gravity the finger
  settles where F = k delta0 / (1 + k sum r_i^2/K_i) = 14.08 N (docs/model.md §7.4: "near 14 N";
  thesis Table 4.3 text: 13.32 N).
"""

import math

import numpy as np
import pytest

from sma_grip_env import system as S
from sma_grip_env.params import DEFAULT, THESIS
from sma_grip_env.simulate import CurrentProfile, simulate

MM = 1e-3
T_AMB = 293.15
MC = 6450.0 * math.pi * (0.391e-3) ** 2 / 4 * (68 * math.pi * 1.961e-3 / math.cos(math.radians(0.06))) * 836.8
HA = 100.0 * math.pi * 0.391e-3 * (68 * math.pi * 1.961e-3 / math.cos(math.radians(0.06)))
T_FLEX, LF = 2.1208e-3, np.array([11.918, 14.670, 10.542]) * MM
K_J = 78.7e6 * 15e-3 * T_FLEX**3 / (12 * LF)
R_ARM = 9e-3 - T_FLEX / 2
F_XI1_NOGRAV = 256.54 * 0.090 / (1 + 256.54 * np.sum(R_ARM**2 / K_J))


def T_analytic(i, t, T0=T_AMB):
    T_ss = T_AMB + i**2 * 3.8 / HA
    return T_ss + (T0 - T_ss) * np.exp(-np.asarray(t) * HA / MC)


def _run(model, state, currents, n, dt=0.01):
    for _ in range(n):
        state = S.step(state, currents, dt, model)
        S.check_finite(state)
    return state


@pytest.mark.parametrize("preset", [THESIS, DEFAULT], ids=lambda p: p.name)
def test_batched_step_equals_unbatched_runs(preset):
    """A batch of 4 different currents (0, 1, 1.7, 2.2 A) for 3 s equals 4 single runs."""
    model = S.build_model(preset.params, "full")
    currents = np.array([0.0, 1.0, 1.7, 2.2])
    batch = _run(model, S.initial_state(model, batch_shape=(4,)), currents, 300)
    for b, i in enumerate(currents):
        single = _run(model, S.initial_state(model), float(i), 300)
        for name, vb, vs in zip(S.State._fields, batch, single):
            np.testing.assert_allclose(vb[b], vs, rtol=1e-12, atol=1e-14, err_msg=name)
    # and they really differ from each other (the test would catch a batch mix-up)
    assert len(set(np.round(batch.T_K, 6))) == 4


def test_initial_state_is_a_rest_point():
    """At rest, in static equilibrium under gravity, at ambient (docs/model.md §7.1): one second at zero
    current moves nothing (the equilibrium solver and the dynamics agree)."""
    for preset in (THESIS, DEFAULT):
        model = S.build_model(preset.params, "full")
        s0 = S.initial_state(model)
        assert float(s0.T_K) == pytest.approx(T_AMB) and float(s0.xi) == 0.0
        s1 = _run(model, s0, 0.0, 100)
        np.testing.assert_allclose(s1.q, s0.q, atol=1e-9)
        np.testing.assert_allclose(s1.qd, 0.0, atol=1e-8)
        assert float(s1.T_K) == pytest.approx(T_AMB, abs=1e-9)


def test_joule_energy_per_step_thesis():
    """Electrical energy of a control step with constant R = 3.8 ohm: i^2 R dt."""
    model = S.build_model(THESIS.params, "full")
    state, joule = S.step_with_energy(S.initial_state(model, batch_shape=(3,)), np.array([0.0, 1.7, 2.0]), 0.01, model)
    np.testing.assert_allclose(joule, np.array([0.0, 1.7, 2.0]) ** 2 * 3.8 * 0.01, rtol=1e-12)


def test_thesis_run_temperature_and_settled_force():
    """Section 4.3.1: 2 A for 8 s. T follows the closed form of eq. 4.44 computed here (the
    thesis preset is linear); the force settles near 14 N (docs/model.md §7.4), i.e. within gravity's
    small effect of the gravity-free equilibrium 14.08 N derived in the module docstring."""
    res = simulate("thesis", CurrentProfile.pulse(2.0, 8.0), duration_s=8.0, dt_s=0.01)
    c = res.columns
    t = c["time_s"]
    np.testing.assert_allclose(c["temperature_C"] + 273.15, T_analytic(2.0, t), rtol=0, atol=1e-9)
    assert c["temperature_C"][-1] == pytest.approx(250.5, abs=0.1)
    F_end = c["tendon_force_N"][-1]
    assert F_end == pytest.approx(F_XI1_NOGRAV, abs=0.1)
    assert 13.0 < F_end < 15.0 and c["austenite_fraction"][-1] == 1.0
    # settled: the last second moves the force by < 0.01 N and the joints by < 0.01 deg
    last = t >= 7.0
    assert np.ptp(c["tendon_force_N"][last]) < 0.01
    for j in (1, 2, 3):
        assert np.ptp(c[f"theta{j}_deg"][last]) < 0.01
    # transformation between As = 70 C and Af = 90 C (Table 4.2): xi(T) is eq. 4.45
    T = c["temperature_C"]
    xi_445 = np.where(T < 70, 0.0, np.where(T > 90, 1.0, 0.5 * (1 - np.cos(np.pi * (T - 70) / 20))))
    np.testing.assert_allclose(c["austenite_fraction"], xi_445, atol=1e-12)
    # the tendon force of eq. 4.47 from the reported stretch, clamped at 0
    F_447 = np.maximum(0.0, 256.54 * (c["austenite_fraction"] * 0.090 - c["tendon_excursion_mm"] * MM))
    np.testing.assert_allclose(c["tendon_force_N"], F_447, atol=1e-9)


def _compare_with_reference(current, on_s, duration_s):
    prof = CurrentProfile.pulse(current, on_s)
    a = simulate("thesis", prof, duration_s=duration_s, dt_s=0.01).columns
    b = simulate("thesis", prof, duration_s=duration_s, dt_s=0.01, reference=True).columns
    np.testing.assert_allclose(a["time_s"], b["time_s"])
    dT = np.max(np.abs(a["temperature_C"] - b["temperature_C"]))
    dth = max(np.max(np.abs(a[f"theta{j}_deg"] - b[f"theta{j}_deg"])) for j in (1, 2, 3))
    dF = np.max(np.abs(a["tendon_force_N"] - b["tendon_force_N"]))
    return a, b, dT, dth, dF


@pytest.mark.slow
def test_fixed_step_matches_reference_thesis_2A_8s():
    """Fixed-step default scene (ROS2, h = 5 ms, exact thermal step) against the solve_ivp
    reference (LSODA, rtol 1e-9) on the thesis run, 2 A for 8 s, 10 s: max |dT| < 0.01 K,
    max |dtheta| < 0.1 deg, max |dF| < 0.01 N (measured 4.6e-6 K, 0.044 deg, 0.0021 N)."""
    a, b, dT, dth, dF = _compare_with_reference(2.0, 8.0, 10.0)
    assert dT < 0.01 and dth < 0.1 and dF < 0.01, (dT, dth, dF)
    # the reference itself follows the closed-form temperature
    T_ref = np.where(b["time_s"] <= 8.0, T_analytic(2.0, b["time_s"]),
                     T_AMB + (T_analytic(2.0, 8.0) - T_AMB) * np.exp(-(b["time_s"] - 8.0) * HA / MC))
    np.testing.assert_allclose(b["temperature_C"] + 273.15, T_ref, atol=1e-4)
    assert b["tendon_force_N"][int(8.0 / 0.01)] == pytest.approx(F_XI1_NOGRAV, abs=0.1)


def test_fixed_step_matches_reference_thesis_1_7A_3s():
    """The chapter 5 drive on the thesis model: 1.7 A for 3 s, 4 s (same bounds)."""
    a, b, dT, dth, dF = _compare_with_reference(1.7, 3.0, 4.0)
    assert dT < 0.01 and dth < 0.1 and dF < 0.01, (dT, dth, dF)
    # 1.7 A for 3 s reaches T_ss - 213.4 K exp(-3/5.28) = 385.7 K (112.6 C)
    assert a["temperature_C"][300] + 273.15 == pytest.approx(T_analytic(1.7, 3.0), abs=1e-9)
    assert a["temperature_C"][300] == pytest.approx(112.6, abs=0.1)


def test_quasistatic_scene_settles_to_the_same_equilibrium():
    """The quasi-static scene drops inertia and damping; once the finger has settled it must
    agree with the full dynamics (same static equilibrium, docs/model.md §2.7)."""
    prof = CurrentProfile.pulse(2.0, 8.0)
    full = simulate("thesis", prof, duration_s=8.0, dt_s=0.01).columns
    qs = simulate("thesis", prof, duration_s=8.0, dt_s=0.01, scene="quasistatic").columns
    assert qs["tendon_force_N"][-1] == pytest.approx(full["tendon_force_N"][-1], abs=1e-3)
    for j in (1, 2, 3):
        assert qs[f"theta{j}_deg"][-1] == pytest.approx(full[f"theta{j}_deg"][-1], abs=0.01)


def test_never_nan_under_random_pwm_and_overheating():
    """Random currents 0-3 A flipping every 10 ms (PWM-like) on a batch of 8 default-preset
    wires, then a long 4 A overheat: finite state, xi in [0, 1], F >= 0 throughout."""
    model = S.build_model(DEFAULT.params, "full")
    rng = np.random.default_rng(11)
    state = S.initial_state(model, batch_shape=(8,))
    for k in range(1500):
        cur = rng.uniform(0.0, 3.0, 8) * (rng.random(8) < 0.5) if k < 1000 else np.full(8, 4.0)
        state = S.step(state, cur, 0.01, model)
        S.check_finite(state)
        assert np.all((state.xi >= 0) & (state.xi <= 1))
    obs = S.observe(state, model)
    assert np.all(obs["force_N"] >= 0) and np.all(np.isfinite(obs["force_N"]))
    assert np.all(state.T_K > 373.15)  # 5 s at 4 A: well above Af


def test_check_finite_raises():
    model = S.build_model(THESIS.params, "full")
    s = S.initial_state(model)
    S.check_finite(s)
    with pytest.raises(FloatingPointError, match="T_K"):
        S.check_finite(s._replace(T_K=np.array(np.nan)))
    with pytest.raises(FloatingPointError, match="qd"):
        S.check_finite(s._replace(qd=np.array([0.0, np.inf, 0.0])))


def test_theta_after_holding_elastic_equals_equilibrium_and_hysteretic_creeps():
    """The task's stroke reference (envs/task.py compile_task): with elastic flexures holding
    xi = 1 for 5 s ends at the static equilibrium; the calibrated Eyring flexures creep toward
    it only slowly — monotone in the holding time and still short of it after 30 s
    (80.4 % / 84.5 % of the equilibrium stroke at 5 s / 30 s, docs/validation.md §5)."""
    from sma_grip_env.params import UNCALIBRATED

    m = S.build_model(UNCALIBRATED.params, "full")
    np.testing.assert_allclose(S.theta_after_holding(1.0, 5.0, m), S.equilibrium_theta(1.0, m), atol=1e-9)
    m = S.build_model(DEFAULT.params, "full")
    ex = lambda th: float(S.fg.tendon_excursion(th, m.finger))  # noqa: E731
    e0, e_eq = ex(S.equilibrium_theta(0.0, m)), ex(S.equilibrium_theta(1.0, m))
    f = [(ex(S.theta_after_holding(1.0, t, m)) - e0) / (e_eq - e0) for t in (1.0, 5.0, 30.0)]
    assert f[0] < f[1] < f[2] < 0.88
    assert 0.78 < f[1] < 0.83 and 0.82 < f[2] < 0.87
    with pytest.raises(Exception, match="duration"):
        S.theta_after_holding(1.0, -1.0, m)
