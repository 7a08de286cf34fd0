"""Numerical stress tests (small versions of ``python -m sma_grip_env.bench.stability``) and the
accuracy benchmark's helpers.

Invariants (see :mod:`sma_grip_env.bench.stability`): finite state, xi in [0, 1], T >= T_amb
- 1e-9 K from an ambient start with currents >= 0, joint angles inside the envelope of the
finger's response to instantaneous xi steps, and the thermal energy balance (Joule =
sensible + latent + convected) closing to 1e-9 of the Joule input.

Expected values computed here:

* thesis wire (Table 4.2, coil 2): m c = 0.27149 J/K, A = pi d L_w = 5.146e-4 m^2, R = 3.8 ohm;
  at constant current T(t) = T_ss + (T_amb - T_ss) exp(-t G / m c), G = h A,
  T_ss = T_amb + i^2 R / G;
* explicit-scheme limits on the thesis finger: the stiffest eigenvalue of the finger Jacobian
  along a closing/opening run is real, lam ~ -1916 1/s, so h_max = 2.785/|lam| = 1.45 ms for
  RK4 (real-axis stability boundary of RK4) and 2/|lam| = 1.04 ms for explicit Euler.
"""

import math

import numpy as np
import pytest

from sma_grip_env import system as S
from sma_grip_env.bench import accuracy as A
from sma_grip_env.bench import stability as ST
from sma_grip_env.envs.task import TaskConfig
from sma_grip_env.params import DEFAULT, THESIS, ParameterError, load_preset, override
from sma_grip_env.physics import thermal
from sma_grip_env.simulate import CurrentProfile, simulate

PRESETS = {"thesis": THESIS, "default": DEFAULT}
I_MAX = 10.0
T_AMB = 293.15
L_W = 68 * math.pi * 1.961e-3 / math.cos(math.radians(0.06))
MC = 6450.0 * math.pi * (0.391e-3) ** 2 / 4 * L_W * 836.8
AREA = math.pi * 0.391e-3 * L_W


def _check(r: ST.StressResult, energy: bool = True) -> None:
    assert r.finite, f"{r.name}: non-finite state at step {r.failed_step}"
    assert 0.0 <= r.xi_min and r.xi_max <= 1.0, (r.xi_min, r.xi_max)
    assert r.T_min_minus_amb_K >= -1e-9, r.T_min_minus_amb_K
    assert r.theta_min_deg >= 0.0 and r.theta_max_deg >= 0.0, (r.theta_min_deg, r.theta_max_deg)
    if energy:
        assert r.energy_joule_J > 0
        assert r.energy_rel <= ST.ENERGY_RTOL, r.energy_rel
        assert r.shadow_diff <= 1e-9, r.shadow_diff


# ------------------------------------------------------------------ adversarial actions
@pytest.mark.parametrize("action", ["random", "bang_bang", "full"])
@pytest.mark.parametrize("preset", ["thesis", "default"])
@pytest.mark.slow
def test_adversarial_actions_keep_the_invariants(preset, action):
    """16 wires with constant convection 1-1000 W/m^2K (log-spaced), currents up to 10 A, dt 20 ms,
    5 s: every invariant at every step, energy balance closed to 1e-9."""
    model = ST.convection_batch(PRESETS[preset], 16, 1.0, 1000.0)
    fn = ST.ACTIONS[action](I_MAX, 3) if action != "full" else ST.action_full(I_MAX)
    _check(ST.stress_run(model, fn, 0.02, 250, 16, name=f"{preset}/{action}"))


@pytest.mark.parametrize("preset", ["thesis", "default"])
@pytest.mark.slow
def test_1kHz_pwm_at_dt_1ms(preset):
    """Current toggling 0 <-> 10 A every 1 ms step (dt = 1e-3) for 2 s, 8 wires h 1-1000."""
    model = ST.convection_batch(PRESETS[preset], 8, 1.0, 1000.0)
    r = ST.stress_run(model, ST.action_pwm(I_MAX), 1e-3, 2000, 8, name=f"{preset}/pwm")
    _check(r)
    assert r.T_max_K > 373.15  # it did heat through the transformation


def test_full_current_for_minutes_matches_the_closed_form():
    """10 A for 3 minutes at dt 0.5 s (100 sub-steps per step) on the thesis wire with h = 1,
    100, 1000 W/m^2K: finite, and T(180 s) is the closed form computed here to 1e-9 relative
    (for h = 1 the wire passes 10^5 K: absurd but valid parameters must not break the numbers)."""
    hs = np.array([1.0, 100.0, 1000.0])
    model = S.with_parameter_sets(S.build_model(THESIS.params, "full"),
                                  [ST.with_convection(THESIS, h).params for h in hs])
    state = S.initial_state(model, batch_shape=(3,))
    prev = state.T_K
    for _ in range(360):
        state = S.step(state, np.full(3, I_MAX), 0.5, model)
        S.check_finite(state)
        assert np.all(state.T_K >= prev)
        prev = state.T_K
    G = hs * AREA
    T_ss = T_AMB + I_MAX**2 * 3.8 / G
    expected = T_ss + (T_AMB - T_ss) * np.exp(-180.0 * G / MC)
    np.testing.assert_allclose(state.T_K, expected, rtol=1e-9)
    assert state.T_K[0] > 1e5 and abs(state.T_K[2] - T_ss[2]) < 1e-6 * T_ss[2]


def test_default_preset_full_current_for_minutes_is_finite_and_monotone():
    """The default wire (Churchill-Chu replaced by constant h 1-1000, radiation, latent heat,
    phase resistance) at 10 A for 3 minutes, dt 0.5 s: T rises monotonically, stays finite."""
    model = ST.convection_batch(DEFAULT, 3, 1.0, 1000.0)
    r = ST.stress_run(model, ST.action_full(I_MAX), 0.5, 360, 3, name="default/full")
    _check(r)
    assert r.T_max_K > 2000.0


@pytest.mark.parametrize("dt", [1e-4, 0.5])
@pytest.mark.parametrize("preset", ["thesis", "default"])
def test_extreme_control_steps(preset, dt):
    """dt = 0.1 ms and dt = 0.5 s with random currents 0-10 A: every invariant."""
    model = ST.convection_batch(PRESETS[preset], 8, 1.0, 1000.0)
    n = 500 if dt < 1e-3 else 40
    _check(ST.stress_run(model, ST.action_random(I_MAX, 1), dt, n, 8, name=f"{preset}/dt{dt}"))


@pytest.mark.parametrize("preset", ["thesis", "default"])
def test_control_dt_does_not_change_the_physics_at_equal_substep(preset):
    """A 0.5 s control step is 100 sub-steps of 5 ms, as 25 steps of 20 ms are: the same states."""
    model = S.build_model(PRESETS[preset].params, "full")
    rng = np.random.default_rng(5)
    cur = rng.uniform(0.0, 4.0, 12)
    a = b = S.initial_state(model)
    for i in cur:
        a = S.step(a, i, 0.5, model)
        for _ in range(25):
            b = S.step(b, i, 0.02, model)
    for name, va, vb in zip(S.State._fields, a, b):
        np.testing.assert_allclose(va, vb, rtol=0, atol=1e-9, err_msg=name)


@pytest.mark.slow
def test_cooling_never_undershoots_ambient():
    """From 600 K at zero current with h = 100-1000 W/m^2K and dt 0.5 s, the wire cools to ambient
    and never below it (trapezoidal enthalpy step, radiation on; closed form on the thesis wire)."""
    for pre in (THESIS, DEFAULT):
        model = ST.convection_batch(pre, 4, 100.0, 1000.0)
        state = S.initial_state(model, batch_shape=(4,), T_K=600.0, xi=1.0)
        for _ in range(200):
            state = S.step(state, 0.0, 0.5, model)
            assert np.all(state.T_K >= T_AMB - 1e-9)
        assert state.T_K[-1] == pytest.approx(T_AMB, abs=1e-6)
        assert np.all(state.xi == 0.0)


def test_step_enthalpy_energy_terms_balance():
    """physics.thermal.step_enthalpy on extreme inputs (T 293-5000 K, xi 0-1, 0-10 A, h up to
    0.5 s, h_conv 1000 W/m^2K + radiation): Joule = sensible + convected + latent to the enthalpy
    solver's tolerance (measured < 6e-12 of the wire enthalpy m c T + m L xi; bound 1e-10).

    No undershoot below ambient wherever h G(T) / (2 m c) <= 1 (the trapezoidal loss term
    keeps T - T_amb >= 0 there); that holds for every T below ~18,000 K at the scenes' sub-steps
    (<= 10 ms). Beyond it (a custom scene with h = 0.5 s and a wire above ~3,900 K) the step
    can undershoot ambient: a known limit of the frozen-G trapezoidal step, see docs/benchmarks.md."""
    rng = np.random.default_rng(2)
    n = 2000
    T = rng.uniform(T_AMB, 5000.0, n)
    xi = rng.uniform(0.0, 1.0, n)
    i = rng.uniform(0.0, I_MAX, n)
    p = ST.with_convection(DEFAULT, 1000.0).params
    mc = thermal.heat_capacity_J_K(p.coil, p.thermal)
    for dt in (1e-4, 5e-3, 1e-2, 0.5):
        T1, xi1, e = thermal.step_enthalpy(T, xi, i, dt, p.coil, p.thermal, p.kinetics)
        lhs = e["joule"]
        rhs = e["stored_sensible"] + e["convected"] + e["latent"]
        enthalpy = mc * T1 + thermal.wire_mass_kg(p.coil, p.thermal) * p.thermal.latent_heat_J_kg
        assert np.max(np.abs(lhs - rhs) / enthalpy) < 1e-10
        assert np.all(np.isfinite(T1)) and np.all((xi1 >= 0) & (xi1 <= 1))
        positive = dt * thermal.conductance_W_K(T, p.coil, p.thermal) / (2 * mc) <= 1.0
        assert positive.all() == (dt <= 1e-2)
        assert np.all(T1[positive] >= T_AMB - 1e-9)


# ------------------------------------------------------------------ stiff flexures, explicit limits
@pytest.mark.parametrize("preset", ["thesis", "default"])
@pytest.mark.slow
def test_stiff_flexures_ros2_stable_rk4_diverges(preset):
    """Flexures 100x stiffer (E x 100): the fastest finger mode is ~100x faster (lam ~ -2e5 1/s,
    RK4 limit ~15 us). The default ROS2 at 5 ms stays stable and comes back to rest (for elastic
    flexures at the static equilibrium of its austenite fraction); RK4 at 1 ms blows up."""
    pre = ST.with_stiff_flexures(PRESETS[preset], 100.0)
    model = S.build_model(pre.params, "full")
    eqs = np.stack([S.equilibrium_theta(0.0, model), S.equilibrium_theta(1.0, model)])
    lo, hi = eqs.min(axis=0), eqs.max(axis=0)
    state = S.initial_state(model, batch_shape=(8,))
    rng = np.random.default_rng(0)
    for k in range(300):
        state = S.step(state, rng.uniform(0.0, I_MAX, 8) if k < 100 else np.zeros(8), 0.02, model)
        S.check_finite(state)
        th = S.fg.theta_from_q(state.q)
        assert np.all(th >= lo - math.radians(5.0)) and np.all(th <= hi + math.radians(5.0))
    assert np.max(np.abs(state.qd)) < 1e-5          # at rest again
    if not model.relax:                             # elastic flexures: at the static equilibrium
        np.testing.assert_allclose(S.fg.theta_from_q(state.q), S.equilibrium_theta(state.xi, model), atol=1e-6)
    ok, _ = ST.follows(pre, "rk4", 1e-3, end_s=0.5)
    assert not ok


def test_explicit_schemes_diverge_past_their_limit_where_ros2_is_stable():
    """Thesis finger, protocol 2 A for 3 s then off, control dt = sub-step = h. Measured limits
    (bench stability): Euler 1.061-1.067 ms, RK4 1.470-1.478 ms. Below them the explicit
    schemes follow the fine ROS2 reference within 1 deg, above they leave it (at 2 ms RK4
    overflows); ROS2 follows at 2 ms and 20 ms."""
    ref = ST.fine_reference(THESIS)
    assert ST.follows(THESIS, "euler", 1.0e-3, ref)[0]
    assert not ST.follows(THESIS, "euler", 1.15e-3, ref)[0]
    assert ST.follows(THESIS, "rk4", 1.4e-3, ref)[0]
    assert not ST.follows(THESIS, "rk4", 1.6e-3, ref)[0]
    assert ST.follows(THESIS, "rk4", 2e-3, ref)[1] == math.inf      # overflow, not just inaccuracy
    for h in (1.6e-3, 2e-3, 20e-3):
        ok, err = ST.follows(THESIS, "ros2", h, ref)
        assert ok, (h, err)


@pytest.mark.slow
def test_predicted_limits_from_the_jacobian():
    """The linear-stability prediction (eigenvalues of the finger Jacobian along the run) gives
    RK4 2.785/|lam| and Euler 2/|lam| for the stiffest, real eigenvalue lam ~ -1916 1/s, and the
    bisection finds the RK4 limit within 2 % of it."""
    h_rk4, lam = ST.predicted_limit(THESIS, "rk4")
    h_eu, lam2 = ST.predicted_limit(THESIS, "euler")
    assert abs(lam.imag) < 1e-6 * abs(lam.real) and lam == lam2
    assert lam.real == pytest.approx(-1916, rel=0.01)
    assert h_rk4 == pytest.approx(2.7853 / abs(lam), rel=1e-3)
    assert h_eu == pytest.approx(2.0 / abs(lam), rel=1e-6)
    lo, hi = ST.measured_limit(THESIS, "rk4", 1.3e-3, 1.7e-3, rel=0.01)
    assert lo == pytest.approx(h_rk4, rel=0.02) and hi > h_rk4


def test_ray_limit_of_the_stability_functions():
    assert ST.ray_limit("euler", -1.0 + 0j) == pytest.approx(2.0, rel=1e-9)
    assert ST.ray_limit("rk4", -1.0 + 0j) == pytest.approx(2.785293563, rel=1e-6)
    assert ST.ray_limit("rk4", 1j) == pytest.approx(2 * math.sqrt(2), rel=1e-6)   # imaginary-axis boundary
    assert ST.ray_limit("euler", 1j) < 1e-5                                       # unstable on the axis


# ------------------------------------------------------------------ invalid parameters
@pytest.mark.parametrize("make, match", [
    (lambda: override(THESIS, {"thermal": {"h_W_m2K": 0.0}}), "h_W_m2K"),
    (lambda: override(THESIS, {"thermal": {"h_W_m2K": float("nan")}}), "h_W_m2K"),
    (lambda: override(DEFAULT, {"thermal": {"convection_scale": -1.0}}), "convection_scale"),
    (lambda: override(THESIS, {"thermal": {"emissivity": 1.5}}), "emissivity"),
    (lambda: override(THESIS, {"thermal": {"R_ohm": float("inf")}}), "R_ohm"),
    (lambda: override(THESIS, {"thermal": {"T_amb_K": 400.0}}), "T_amb_K"),
    (lambda: override(THESIS, {"finger": {"E_Pa": -78.7e6}}), "E_Pa"),
    (lambda: override(THESIS, {"finger": {"t_m": [20e-3, 20e-3, 20e-3]}}), "t_m"),
    (lambda: override(DEFAULT, {"kinetics": {"As_K": 400.0}}), "As_K"),
    (lambda: override(DEFAULT, {"thermal": {"convection": "forced"}}), "convection"),
    (lambda: override(THESIS, {"thermal": {"h_W_m2k": 10.0}}), "h_W_m2k"),
    (lambda: S.Scene("x", substep_s=0.0), "substep_s"),
    (lambda: S.Scene("x", substep_s=float("nan")), "substep_s"),
    (lambda: S.Scene("x", integrator="rk45"), "integrator"),
    (lambda: S.get_scene("turbo"), "turbo"),
    (lambda: TaskConfig(I_max_A=0.0), "I_max_A"),
    (lambda: TaskConfig(I_max_A=float("nan")), "I_max_A"),
    (lambda: TaskConfig(dt_s=-0.02), "dt_s"),
    (lambda: CurrentProfile((0.0, 1.0), (2.0, -1.0)), "current_A"),
    (lambda: simulate("thesis", dt_s=0.0), "dt"),
    (lambda: simulate("thesis", dt_s=float("inf")), "dt"),
])
def test_invalid_parameters_are_rejected_before_any_simulation(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_invalid_parameters_in_the_env_are_rejected():
    import gymnasium as gym

    for kw, match in (({"I_max_A": -2.0}, "I_max_A"), ({"dt_s": 0.0}, "dt_s"), ({"scene": "turbo"}, "turbo")):
        with pytest.raises(ParameterError, match=match):
            gym.make("sma_grip_env:SMAGrip-v0", **kw)


# ------------------------------------------------------------------ accuracy benchmark helpers
@pytest.mark.parametrize("preset", ["thesis", "default"])
def test_run_kernel_is_system_step(preset):
    """The benchmark's compiled driver runs the same kernel as system.step."""
    model = S.build_model(PRESETS[preset].params, "full")
    cur = np.concatenate([np.full(100, 2.5), np.zeros(50)])
    T, xi, Y, J = A.run_kernel(model, cur, 0.02)
    s = S.initial_state(model)
    for k, i in enumerate(cur):
        s, joule = S.step_with_energy(s, i, 0.02, model)
        assert float(joule) == pytest.approx(J[k], rel=1e-9, abs=1e-15)
    assert float(s.T_K) == pytest.approx(T[-1], abs=1e-8)
    assert float(s.xi) == pytest.approx(xi[-1], abs=1e-10)
    np.testing.assert_allclose(s.q, Y[-1, 0:3], atol=1e-9)


def test_grip_cycle_definition():
    """Close latency from the first switch-on to the first excursion >= closed; open latency from
    the last switch-off to the first excursion <= open after it; linear interpolation."""
    bp = A.BenchProfile("p", CurrentProfile((0.0, 0.5, 1.0, 2.0, 3.0), (0.0, 2.0, 0.0, 1.0, 0.0)), 6.0, "")
    assert (bp.t_on_s, bp.t_off_s) == (0.5, 3.0)
    t = np.arange(0, 6.01, 0.1)
    ex = np.interp(t, [0, 0.5, 1.5, 3.0, 5.0, 6.0], [0.0, 0.0, 10.0, 10.0, 0.0, 0.0])
    traj = A.Trajectory(t, t * 0, t * 0, np.zeros((t.size, 3)), ex, t * 0)
    m = A.grip_cycle(traj, bp, closed_m=9.0, open_m=5.0)
    assert m["close_latency_s"] == pytest.approx(1.4 - 0.5)
    assert m["open_latency_s"] == pytest.approx(4.0 - 3.0)
    assert m["cycle_time_s"] == pytest.approx(4.0 - 0.5)
    never = A.grip_cycle(traj, bp, closed_m=11.0, open_m=5.0)
    assert all(math.isnan(v) for v in never.values())


def test_profiles_switch_on_the_100ms_grid():
    """Every switch time of the standard profiles is a multiple of 100 ms, hence of every
    benchmark dt (1, 5, 10, 20, 50 ms): the fixed-step runs sample the current exactly."""
    for bp in A.standard_profiles(0).values():
        ts = np.asarray(bp.profile.times_s)
        assert np.allclose(ts * 10, np.round(ts * 10), atol=1e-9), bp.name
        assert bp.profile.currents_A[-1] == 0.0 and bp.t_off_s < bp.duration_s
    assert A.random_profile(1) != A.random_profile(2) and A.random_profile(1) == A.random_profile(1)


def test_pareto_mask():
    pts = [{"wall_per_sim_s": 1.0, "e": 1.0, "stable": 1}, {"wall_per_sim_s": 2.0, "e": 0.5, "stable": 1},
           {"wall_per_sim_s": 2.5, "e": 0.7, "stable": 1}, {"wall_per_sim_s": 0.5, "e": 0.1, "stable": 0}]
    assert A.pareto_mask(pts, ("e",)) == [True, True, False, False]


def test_pareto_with_paired_cost_repeats():
    """Paired timing rounds: a tie within the ratio's noise is no dearer (so equal cost and a
    lower error dominates), equal errors need a cost lower in >= 90 % of the rounds."""
    base = np.array([1.0, 1.2, 0.9, 1.5, 1.1, 1.0, 1.3, 0.95, 1.05, 1.2])
    a = {"wall_per_sim_s": 1.0, "e": 1.0, "stable": 1, "_cost_rounds": base}
    tie = {"wall_per_sim_s": 1.0, "e": 1.0, "stable": 1, "_cost_rounds": base * np.array([1.02, 0.98] * 5)}
    assert A._cost_order(tie, a, 0.0) == (True, False)
    assert not A._dominates(tie, a, ("e",), 0.0) and not A._dominates(a, tie, ("e",), 0.0)
    better = dict(tie, e=0.9)
    assert A._dominates(better, a, ("e",), 0.0)
    cheap = dict(a, _cost_rounds=base * 0.97)
    assert A._cost_order(cheap, a, 0.0) == (True, True) and A._dominates(cheap, a, ("e",), 0.0)
    w = A.cost_repeats({"x": [(S.build_model(THESIS.params, "full"), np.zeros(5), 0.02)]}, rounds=3)
    assert w["x"].shape == (3,) and np.all(w["x"] > 0)


def test_default_scene_accuracy_on_a_short_thesis_run():
    """Smoke run of the accuracy benchmark: thesis preset, 1.7 A for 3 s, 6.5 s; the env's default
    (scene full, dt 20 ms) against the reference: angle < 0.5 deg, T < 0.05 K, cycle-time error
    < 10 ms (bench accuracy measures 0.028 deg, 2.3e-6 K (the reference's floor), 1.6e-5 s on
    the 35 s version)."""
    bp = A.BenchProfile("short", CurrentProfile.pulse(1.7, 3.0), 6.5, "")
    pre = load_preset("thesis")
    ref = A.reference_run(pre, bp)
    traj, wall = A.fixed_step_run(S.build_model(pre.params, "full"), bp, 0.02, min_time_s=0.0, max_repeats=1)
    e = A.state_errors(traj, ref)
    closed, opened = A.thresholds(pre)
    m, mr = A.grip_cycle(traj, bp, closed, opened), A.grip_cycle(ref, bp, closed, opened)
    assert e["err_theta_deg"] < 0.5 and e["err_T_K"] < 0.05
    assert abs(m["cycle_time_s"] - mr["cycle_time_s"]) < 0.01
    assert mr["cycle_time_s"] == pytest.approx(5.347, abs=0.01)
