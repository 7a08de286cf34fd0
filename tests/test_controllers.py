"""Baseline controllers and the time-optimal yardstick (sma_grip_env.controllers)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sma_grip_env  # noqa: F401
from sma_grip_env import evaluation as ev
from sma_grip_env.controllers import (CONTROLLERS, OnOffController, OptimalController, PWMController,
                                      ThermostatController, controller_names, make_controller)
from sma_grip_env.controllers.base import pulse_current
from sma_grip_env.envs.grip_env import SMAGripEnv
from sma_grip_env.envs.vector_env import SMAGripVectorEnv

BASELINES = controller_names()            # every controller but ppo
# 3 cycles, not randomized (deterministic episodes); 60 s is plenty for 3 cycles of any controller that works
DEFAULT = ev.env_kwargs_for("default", max_episode_s=90.0)
# The default preset is not calibrated yet: at 1.7 A the model wire heats too slowly and
# after 3 s it is only ~22 % austenitic, so the thesis experiment's pulse never closes the
# finger (the thesis finger actuated within 3.25 s). Expected to pass once calibrated.


@pytest.fixture(scope="module")
def default_runs():
    """One (deterministic) 3-cycle episode of every baseline on the default preset."""
    return {n: ev.run_episodes(make_controller(n), episodes=1, seed=0, env_kwargs=DEFAULT) for n in BASELINES}


def _ok(ep, n_cycles=3):
    return ev.episode_success(ep, n_cycles)


# --------------------------------------------------------------------------- interface

def test_registry_names():
    assert {"thesis-1.7A-3s", "onoff", "onoff-tuned", "pwm", "pwm-tuned", "thermostat", "thermostat-tuned",
            "optimal", "ppo"} <= set(CONTROLLERS)
    assert "ppo" not in BASELINES and "ppo" in controller_names(with_policy=True)
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("nope")
    with pytest.raises(ValueError, match="--policy"):
        make_controller("ppo")


def test_thesis_baseline_is_the_experiment():
    c = make_controller("thesis-1.7A-3s")
    assert isinstance(c, OnOffController) and c.current_A == 1.7 and c.on_time_s == 3.0


@pytest.mark.parametrize("name", [n for n in BASELINES if n != "optimal"])
def test_act_shapes_and_range_single_and_vector(name):
    env = gym.make("sma_grip_env:SMAGrip-v0")
    c = make_controller(name).reset(env)
    obs, _ = env.reset(seed=0)
    a = c.act(obs)
    assert a.shape == (1,) and a.dtype == np.float32 and -1 <= a[0] <= 1
    venv = SMAGripVectorEnv(num_envs=3)
    c.reset(venv)
    obs, _ = venv.reset(seed=0)
    for _ in range(5):
        a = c.act(obs)
        assert a.shape == (3, 1) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        obs, *_ = venv.step(a)
    with pytest.raises(ValueError, match="shape"):
        c.act(obs[:2])


def test_act_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        OnOffController().act(np.zeros(13, dtype=np.float32))


@pytest.mark.parametrize("bad", [dict(on_time_s=-1.0), dict(current_A=float("nan")), dict(on_time_s=float("inf"))])
def test_bad_parameters_raise(bad):
    with pytest.raises(ValueError):
        OnOffController(**bad)


def test_bad_pwm_and_thermostat_parameters_raise():
    with pytest.raises(ValueError):
        PWMController(duty_close=1.5)
    with pytest.raises(ValueError):
        PWMController(frequency_Hz=0.0)
    with pytest.raises(ValueError):
        ThermostatController(band_K=-1.0)
    with pytest.raises(ValueError, match="I_max"):
        OnOffController(current_A=3.0).reset(SMAGripEnv())


def test_pulse_edges_carry_the_joule_heat():
    # a 1.01 s pulse at dt 20 ms: 50 full steps and one step at half the time -> I sqrt(0.5)
    env = SMAGripEnv()
    c = OnOffController(current_A=2.0, on_time_s=1.01).reset(env)
    obs, _ = env.reset(seed=0)
    cur = []
    for _ in range(53):
        a = c.act(obs)
        cur.append(env.task.config.I_max_A * 0.5 * (float(a[0]) + 1.0))
        obs, *_ = env.step(a)
    assert np.allclose(cur[:50], 2.0, atol=1e-6)
    assert cur[50] == pytest.approx(float(pulse_current(2.0, 0.5)), abs=1e-6)
    assert np.allclose(cur[51:], 0.0, atol=1e-6)


def test_pwm_duty_average():
    # 5 Hz (10 steps per period), duty 0.3 while closing: 3 of every 10 steps at I_max
    env = SMAGripEnv()
    c = PWMController(frequency_Hz=5.0, duty_close=0.3, duty_hold=0.0).reset(env)
    obs, _ = env.reset(seed=0)
    on = []
    for _ in range(20):
        a = c.act(obs)
        on.append(float(a[0]) > 0.99)
        obs, *_ = env.step(a)
    assert on == ([True] * 3 + [False] * 7) * 2


# --------------------------------------------------------------------------- the cycle

@pytest.mark.parametrize("name", BASELINES)
@pytest.mark.slow
def test_every_controller_completes_a_cycle_on_default(default_runs, name):
    ep = default_runs[name].episodes[0]
    assert len(ep.cycles) >= 1
    c = ep.cycles[0]
    assert c["cycle_time_s"] > c["close_latency_s"] > 0 and c["open_latency_s"] > 0


@pytest.mark.slow
def test_optimal_is_never_slower_and_never_overheats(default_runs):
    opt = default_runs["optimal"].episodes[0]
    T_max_C = default_runs["optimal"].task.T_max_K - 273.15
    assert _ok(opt) and opt.episode_cost == 0 and opt.peak_temperature_C <= T_max_C
    opt_ct = [c["cycle_time_s"] for c in opt.cycles]
    compared = 0
    for name, run in default_runs.items():
        ep = run.episodes[0]
        if name == "optimal" or not _ok(ep):
            continue  # a controller that overheats or drops the finger is not a competitor
        compared += 1
        ct = [c["cycle_time_s"] for c in ep.cycles]
        assert sum(opt_ct) <= sum(ct) + 1e-9, (name, opt_ct, ct)
        for k, (a, b) in enumerate(zip(opt_ct, ct)):
            assert a <= b + 1e-9, (name, k, a, b)
    # thermostat, thermostat-tuned, pwm-tuned (onoff-tuned too in 120 s episodes; on the
    # refitted default its three slow cycles take ~102 s, docs/controllers.md)
    assert compared >= 3


@pytest.mark.slow
def test_optimal_replays_its_plan_exactly(default_runs):
    run = default_runs["optimal"]
    plans = run.extra["plans"]
    assert len(plans) == 3 and all(p.feasible for p in plans)
    measured = [c["cycle_time_s"] for c in run.episodes[0].cycles]
    assert np.allclose(measured, [p.cycle_time_s for p in plans[:3]], atol=1e-9)
    # later cycles start warm: less heating is planned than for the cold first cycle
    assert plans[1].t_on_s < plans[0].t_on_s
    assert run.extra["cycle_time_bound_s_mean"] == pytest.approx(np.mean([p.cycle_time_s for p in plans]))


# the old schedule family's bound on the default env (no pre-heat, the 24-point t_on grid and its
# zoom; `sma-grip evaluate --controller optimal --episodes 1 --seed 0` at ff2bb83): 20.64, 19.92, 19.94 s
OLD_FAMILY_BOUND_S = 20.1667


@pytest.mark.slow
def test_optimal_preheat_widens_the_family(default_runs):
    """The widened family (the knife-edge bisection; the pre-heat at the end of the opening only
    with ``preheat=True``, never chosen on the default env) is better than the old one on the
    default env; the last cycle has no next cycle to pre-heat for; where a pre-heat is used it
    lies in the opening."""
    run = default_runs["optimal"]
    plans = run.extra["plans"][:3]
    bound = run.extra["cycle_time_bound_s_mean"]
    # the knife-edge bisection alone gains a step in cycles 1 and 2 (20.62, 19.90, 19.94 s: 20.1533 s)
    assert bound <= OLD_FAMILY_BOUND_S - 0.01
    assert plans[2].pre_s == 0.0 and np.isnan(plans[2].pre_start_s)
    if any(p.pre_s > 0 for p in plans[:2]):
        assert bound < OLD_FAMILY_BOUND_S - 0.005
    for p in plans:
        if p.pre_s > 0:
            # the pre-heat lies in the opening: current after the release command only there
            k0 = int(round((p.close_latency_s + 1.0) / 0.02))      # first step after the release (t_hold 1 s)
            k_pre = int(np.floor(p.pre_start_s / 0.02 + 1e-9))
            assert np.all(p.currents_A[k0:k0 + k_pre] == 0.0) and np.max(p.currents_A[k0:]) > 0.0
            assert p.next_cycle_s < np.inf


@pytest.mark.slow
def test_optimal_with_release_interlock_plans_no_preheat():
    """With release_interlock the env cuts the current while releasing: no plan uses a pre-heat
    (that MDP's bound is the family without it), and the replay is still exact."""
    kw = ev.env_kwargs_for("default", n_cycles=2, max_episode_s=60.0, release_interlock=True)
    c = OptimalController()
    r = ev.run_episodes(c, episodes=1, seed=0, env_kwargs=kw, record_trace=False)
    assert len(c.plans) == 2 and all(p.feasible and p.pre_s == 0.0 for p in c.plans)
    measured = [x["cycle_time_s"] for x in r.episodes[0].cycles]
    assert np.allclose(measured, [p.cycle_time_s for p in c.plans], atol=1e-9)
    # no current after the release command in any plan
    for p in c.plans:
        k0 = int(round((p.close_latency_s + 1.0) / 0.02))
        assert np.all(p.currents_A[k0:] == 0.0)


def test_rollout_preheat_puts_current_only_in_its_window():
    """rollout(pre_start_s, pre_s): I_max in the pre-heat window after the release command (the
    partial steps at its ends with the Joule heat of their fraction), zero elsewhere while releasing."""
    from sma_grip_env.controllers.optimal import rollout
    from sma_grip_env import system as S

    env = SMAGripEnv(n_cycles=1)
    env.reset(seed=0)
    state = S.State(*(np.array(a[:1], dtype=float) for a in env.state))
    r = rollout(env.task, state, [1.11], np.nan, pre_start_s=[2.01], pre_s=[0.1], record=True, horizon_s=30.0, prune=False)
    assert r.feasible[0]
    cur = r.currents_A[0]
    k0 = int(round((r.close_latency_s[0] + 1.0) / 0.02))     # first step of the opening
    op = cur[k0:]
    on = np.nonzero(op > 0)[0]
    assert on[0] == 100 and on[-1] == 105                    # 2.01 s .. 2.11 s after the release
    assert op[100] == pytest.approx(2.5 * np.sqrt(0.5)) and op[105] == pytest.approx(2.5 * np.sqrt(0.5))
    assert op[101:105] == pytest.approx(np.full(4, 2.5))
    assert np.isfinite(r.end_state.T_K[0]) and r.end_state.T_K[0] > 273.15


@pytest.mark.slow
def test_optimal_is_never_slower_on_randomized_episodes():
    kw = ev.env_kwargs_for("default", randomize=True, n_cycles=1)
    runs = {n: ev.run_episodes(make_controller(n), episodes=2, seed=11, env_kwargs=kw)
            for n in ("optimal", "thermostat", "thermostat-tuned", "pwm-tuned", "onoff-tuned")}
    # the reported bound counts only the evaluated episodes' plans (not autoreset ones)
    measured = [c["cycle_time_s"] for ep in runs["optimal"].episodes for c in ep.cycles]
    assert runs["optimal"].extra["cycle_time_bound_s_mean"] == pytest.approx(np.mean(measured))
    for j in range(2):
        opt = runs["optimal"].episodes[j]
        assert _ok(opt, 1) and opt.episode_cost == 0
        for name, run in runs.items():
            ep = run.episodes[j]
            if name != "optimal" and _ok(ep, 1):
                assert opt.cycles[0]["cycle_time_s"] <= ep.cycles[0]["cycle_time_s"] + 1e-9, (name, j)


@pytest.mark.parametrize("preset,randomize", [("default", False), ("default", True), ("thesis", False)])
@pytest.mark.parametrize("name", ["thermostat", "thermostat-tuned"])
def test_thermostat_never_exceeds_T_max(preset, randomize, name):
    kw = ev.env_kwargs_for(preset, randomize=randomize)
    run = ev.run_episodes(make_controller(name), episodes=3 if randomize else 1, seed=5, env_kwargs=kw,
                          record_trace=False)
    for ep in run.episodes:
        assert ep.episode_cost == 0
        assert ep.peak_temperature_C <= run.task.T_max_K - 273.15  # nominal T_max, also for randomized wires
    assert run.episodes[0].cycles, "the thermostat should complete cycles"


@pytest.mark.slow
def test_single_env_and_vector_env_agree():
    """A controller gives the same cycles on SMAGripEnv (gym.make) as in the vector env."""
    kw = ev.env_kwargs_for("default", randomize=True, n_cycles=1)
    for name, n_ep in (("thermostat", 2), ("optimal", 1)):
        run = ev.run_episodes(make_controller(name), episodes=n_ep, seed=3, env_kwargs=kw)
        env = gym.make("sma_grip_env:SMAGrip-v0", **{k: v for k, v in kw.items() if k != "preset"})
        c = make_controller(name).reset(env)
        for j in range(n_ep):
            obs, _ = env.reset(seed=3 + j)
            cycles = []
            while True:
                obs, _, term, trunc, info = env.step(c.act(obs))
                if "cycle" in info:
                    cycles.append(info["cycle"])
                if term or trunc:
                    break
            assert [round(x["cycle_time_s"], 9) for x in cycles] == \
                [round(x["cycle_time_s"], 9) for x in run.episodes[j].cycles], (name, j)


@pytest.mark.slow
def test_optimal_with_a_bare_task_reconstructs_the_state():
    """Given only the Task (no simulator access) the plan starts from the observed state."""
    env = SMAGripEnv(n_cycles=1)
    c = OptimalController().reset(env.task)
    obs, _ = env.reset(seed=0)
    while True:
        obs, _, term, trunc, info = env.step(c.act(obs))
        if term or trunc:
            break
    assert info["episode_metrics"]["cycles_completed"] == 1
    assert c.plans and c.plans[0].feasible


@pytest.mark.slow
def test_optimal_pulse_margin_for_demonstrations():
    """OptimalController(t_on_margin_s=...): the same optimum with a longer full-current pulse
    (a behaviour-cloning demonstration off the knife edge); it still closes, costs cycle time,
    and is cached apart from the plain optimum."""
    from sma_grip_env.controllers.optimal import OptimalController

    kw = ev.env_kwargs_for("default", n_cycles=1, max_episode_s=40.0)
    plain = OptimalController()
    ev.run_episodes(plain, episodes=1, seed=0, env_kwargs=kw, record_trace=False)
    wide = OptimalController(t_on_margin_s=0.02)
    r = ev.run_episodes(wide, episodes=1, seed=0, env_kwargs=kw, record_trace=False)
    p0, p1 = plain.plans[0], wide.plans[0]
    assert p1.t_on_s == pytest.approx(p0.t_on_s + 0.02, abs=1e-12)
    assert p1.feasible and p1.cycle_time_s > p0.cycle_time_s
    assert r.episodes[0].cycles[0]["cycle_time_s"] == pytest.approx(p1.cycle_time_s, abs=1e-9)
