"""Tests of the single SMAGrip environment (the grip-cycle task of envs/task.py): API conformance, spaces, seeding,
pickling, robustness to extreme actions, task semantics, rendering, SB3 training, errors."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import sma_grip_env  # noqa: F401  (registers the ids)
from conftest import ENV_IDS, PRESETS, assert_same, run_python
from sma_grip_env.envs.task import PHASE_NAMES
from sma_grip_env.envs.grip_env import SMAGripEnv
from sma_grip_env.params import KELVIN_OFFSET
from sma_grip_env.physics import thermal

FAST = {"scene": "fast"}
CYCLE_KEYS = ("close_latency_s", "open_latency_s", "cycle_time_s", "peak_temperature_C",
              "time_above_T_max_s", "energy_J", "grip_force_N")
GRIP_CMD, HOLDING = 6, 8  # observation indices (observation table)


def close_then_release(obs) -> np.ndarray:
    """Full current while the finger is closing (grip command on, not yet holding), else zero."""
    closing = obs[GRIP_CMD] > 0.5 and obs[HOLDING] < 0.5
    return np.array([1.0 if closing else -1.0], dtype=np.float32)


def rollout(env, seed, n_steps, action_seed=123, options=None):
    """Random-action rollout; resets (without a seed) at episode ends. Returns the transcript."""
    rng = np.random.default_rng(action_seed)
    out = [env.reset(seed=seed, options=options)]
    for _ in range(n_steps):
        a = rng.uniform(-1.0, 1.0, size=(1,)).astype(np.float32)
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


# ---------------------------------------------------------------- 1. API checkers, registration
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("kwargs", [{}, {"randomization": True}, {"action_repeat": 5},
                                    {"markov_observation": True, "action_repeat": 10, "release_interlock": True}],
                         ids=["nominal", "randomized", "action_repeat", "markov_interlock"])
def test_env_checkers_pass_without_warnings(env_id, kwargs):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, **kwargs)
    # warm-up outside the recorder (first calls may compile kernels); the checks themselves
    # must then be silent
    env.reset(seed=0)
    env.step(env.action_space.sample())
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert [f"{w.category.__name__}: {w.message}" for w in record] == []
    env.close()


@pytest.mark.slow
def test_make_registered_id_in_fresh_subprocess():
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('sma_grip_env:SMAGrip-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "obs, r, te, tr, info = env.step(env.action_space.high)\n"
        "print('OK', obs.shape, obs.dtype, type(r).__name__, type(te).__name__, env.spec.id)\n"
    )
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    assert "OK (13,) float32 float bool SMAGrip-v0" in res.stdout, res.stdout + res.stderr


@pytest.mark.parametrize("env_id, preset", list(zip(ENV_IDS, PRESETS)))
def test_registered_ids_select_their_preset(env_id, preset):
    env = gym.make(env_id)
    assert env.unwrapped.config.preset == preset
    assert env.spec.kwargs["preset"] == preset


# ---------------------------------------------------------------- 2. spaces, types, time limit
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spaces_and_step_types(env_id):
    env = gym.make(env_id, **FAST)
    a_sp, o_sp = env.action_space, env.observation_space
    assert isinstance(a_sp, spaces.Box) and a_sp.shape == (1,) and a_sp.dtype == np.float32
    assert np.all(a_sp.low == -1.0) and np.all(a_sp.high == 1.0)
    assert isinstance(o_sp, spaces.Box) and o_sp.dtype == np.float32 and o_sp.shape == (13,)
    assert np.all(np.isfinite(o_sp.low)) and np.all(np.isfinite(o_sp.high)) and np.all(o_sp.low < o_sp.high)

    obs, info = env.reset(seed=1)
    assert obs.dtype == np.float32 and o_sp.contains(obs)
    assert isinstance(info, dict)
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, (1,)).astype(np.float32))
        assert type(r) is float and math.isfinite(r)
        assert type(te) is bool and type(tr) is bool
        # a float (np.float64, a subclass with a dtype: TorchRL's info reader needs one)
        assert isinstance(info["cost"], float) and info["cost"].dtype == np.float64 and info["cost"] >= 0.0
        assert obs.dtype == np.float32 and o_sp.contains(obs)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_one_time_limit_the_envs_own(env_id):
    """Issue 14 case 7: no step count is registered (it ignored dt_s), so gym.make adds no
    TimeLimit; the env truncates after max_episode_s for any dt_s."""
    env = gym.make(env_id)
    assert env.spec.max_episode_steps is None
    w = env
    while w is not env.unwrapped:
        assert not isinstance(w, gym.wrappers.TimeLimit)
        w = w.env


@pytest.mark.parametrize("dt_s, max_episode_s, steps", [(0.01, 0.2, 20), (0.03, 0.2, 7), (0.02, 0.2, 10)])
def test_time_limit_follows_dt_and_max_episode_s(dt_s, max_episode_s, steps):
    env = gym.make("sma_grip_env:SMAGrip-v0", dt_s=dt_s, max_episode_s=max_episode_s, n_cycles=1)
    env.reset(seed=0)
    for k in range(1, steps + 1):
        _, _, te, tr, _ = env.step(np.array([-1.0], dtype=np.float32))
        assert not te
        assert tr == (k == steps), (k, steps)   # the first step with k dt >= max_episode_s


def test_time_limit_wrapper_truncates():
    env = gym.make("sma_grip_env:SMAGrip-v0", max_episode_steps=7, **FAST)
    env.reset(seed=0)
    for k in range(1, 8):
        _, _, te, tr, _ = env.step(np.array([-1.0], dtype=np.float32))
        assert not te
        assert tr == (k == 7)


def test_env_truncates_after_max_episode_s():
    env = gym.make("sma_grip_env:SMAGrip-v0", max_episode_s=0.2, **FAST)  # 10 steps of 20 ms
    env.reset(seed=0)
    for k in range(1, 11):
        _, _, te, tr, info = env.step(np.array([0.0], dtype=np.float32))
        assert not te
        assert tr == (k == 10)
    assert info["episode_metrics"]["episode_steps"] == 10
    assert info["episode_metrics"]["cycles_completed"] == 0


# ---------------------------------------------------------------- 3. seeding and reset options
@pytest.mark.parametrize("randomization", [False, True], ids=["nominal", "randomized"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout(env_id, randomization):
    kw = dict(FAST, max_episode_s=0.3, randomization=randomization)  # 15-step episodes, resets inside
    a = rollout(gym.make(env_id, **kw), seed=42, n_steps=40)
    b = rollout(gym.make(env_id, **kw), seed=42, n_steps=40)
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b)):
        assert len(x) == len(y)
        assert np.array_equal(x[0], y[0]), f"obs differ at record {k}"
        for u, v in zip(x[1:], y[1:]):
            assert_same(u, v, f"record {k}")
    if randomization:
        resets = [rec[1] for rec in a if len(rec) == 2]
        assert len(resets) >= 3 and all("sampled_parameters" in r for r in resets)
        # resets without a seed continue the RNG: every episode gets its own draw
        draws = {tuple(r["sampled_parameters"].values()) for r in resets}
        assert len(draws) == len(resets)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_different_seeds_sample_different_parameters(env_id):
    env = gym.make(env_id, randomization=True, **FAST)
    rnd = env.unwrapped.config.randomization
    draws = []
    for seed in (0, 1, 2):
        _, info = env.reset(seed=seed)
        sp = info["sampled_parameters"]
        assert set(sp) == {"convection_scale", "resistance_scale", "T_amb_offset_K", "transformation_offset_K"}
        for k, v in sp.items():
            lo, hi = getattr(rnd, k)
            assert type(v) is float and lo <= v <= hi, (k, v)
        draws.append(tuple(sp.values()))
    for i in range(3):
        for j in range(i + 1, 3):
            assert all(x != y for x, y in zip(draws[i], draws[j])), (draws[i], draws[j])


def test_randomized_ambient_sets_initial_temperature():
    env = gym.make("sma_grip_env:SMAGrip-v0", randomization=True, **FAST)
    obs, info = env.reset(seed=3)
    T_amb_C = env.unwrapped._base_task.preset.params.thermal.T_amb_K - KELVIN_OFFSET
    assert obs[0] == pytest.approx(T_amb_C + info["sampled_parameters"]["T_amb_offset_K"], abs=1e-4)


def test_nominal_reset_has_no_sampled_parameters():
    env = gym.make("sma_grip_env:SMAGrip-v0", **FAST)
    _, info = env.reset(seed=0)
    assert "sampled_parameters" not in info


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_initial_temperature_option(env_id):
    env = gym.make(env_id, **FAST)
    obs, _ = env.reset(seed=0, options={"initial_temperature_C": 80})
    assert obs[0] == pytest.approx(80.0, abs=1e-4)
    assert float(env.unwrapped.state.T_K[0]) == pytest.approx(80.0 + KELVIN_OFFSET, abs=1e-12)
    # the next reset without the option starts at ambient again
    obs2, _ = env.reset()
    T_amb_C = env.unwrapped.task.preset.params.thermal.T_amb_K - KELVIN_OFFSET
    assert obs2[0] == pytest.approx(T_amb_C, abs=1e-4)
    # well above Af the wire starts austenitic (xi on the heating curve)
    Af_C = env.unwrapped.task.preset.params.kinetics.Af_K - KELVIN_OFFSET
    obs3, _ = env.reset(options={"initial_temperature_C": Af_C + 20.0})
    assert obs3[1] == pytest.approx(1.0, abs=1e-6)


def test_randomize_option_applies_to_that_reset_only():
    env = gym.make("sma_grip_env:SMAGrip-v0", **FAST)  # randomization off by default
    _, info = env.reset(seed=5, options={"randomize": True})
    assert "sampled_parameters" in info
    assert env.unwrapped.task is not env.unwrapped._base_task
    _, info = env.reset()
    assert "sampled_parameters" not in info
    assert env.unwrapped.task is env.unwrapped._base_task

    env_r = gym.make("sma_grip_env:SMAGrip-v0", randomization=True, **FAST)
    _, info = env_r.reset(seed=5, options={"randomize": False})
    assert "sampled_parameters" not in info
    _, info = env_r.reset()
    assert "sampled_parameters" in info


def test_randomize_option_equals_randomized_config():
    """options={"randomize": True} draws exactly what randomization=True draws for that seed."""
    a = gym.make("sma_grip_env:SMAGrip-v0", **FAST)
    b = gym.make("sma_grip_env:SMAGrip-v0", randomization=True, **FAST)
    oa, ia = a.reset(seed=11, options={"randomize": True})
    ob, ib = b.reset(seed=11)
    assert np.array_equal(oa, ob)
    assert_same(ia, ib)


def test_unknown_reset_option_raises():
    env = gym.make("sma_grip_env:SMAGrip-v0", **FAST)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options={"temperature": 80})


def test_step_before_reset_raises():
    env = SMAGripEnv(**FAST)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1, dtype=np.float32))


# ---------------------------------------------------------------- 5. pickling
@pytest.mark.parametrize("randomization", [False, True], ids=["nominal", "randomized"])
def test_pickled_env_steps_identically(randomization):
    env = gym.make("sma_grip_env:SMAGrip-v0", max_episode_s=0.3, randomization=randomization, **FAST)
    env.reset(seed=7)
    for _ in range(5):
        env.step(np.array([0.7], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(1)
    for k in range(30):  # crosses two episode ends: the RNG state travels with the pickle
        a = rng.uniform(-1, 1, (1,)).astype(np.float32)
        x, y = env.step(a), clone.step(a)
        assert np.array_equal(x[0], y[0]), k
        for u, v in zip(x[1:], y[1:]):
            assert_same(u, v, f"step {k}")
        if x[2] or x[3]:
            (o1, i1), (o2, i2) = env.reset(), clone.reset()
            assert np.array_equal(o1, o2)
            assert_same(i1, i2)


def test_unwrapped_env_pickles_before_reset():
    env = SMAGripEnv(**FAST)
    clone = pickle.loads(pickle.dumps(env))
    o1, _ = env.reset(seed=2)
    o2, _ = clone.reset(seed=2)
    assert np.array_equal(o1, o2)


# ---------------------------------------------------------------- 6. random and extreme actions
def _sequence(name, n, seed=0):
    if name == "all_min":
        return np.full(n, -1.0)
    if name == "all_max":
        return np.full(n, 1.0)
    if name == "alternating":
        return np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    return np.random.default_rng(seed).uniform(-1.0, 1.0, n)


@pytest.mark.parametrize("sequence", ["all_min", "all_max", "alternating", "uniform"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_extreme_action_sequences_stay_in_bounds(env_id, sequence):
    env = gym.make(env_id)  # default (full) scene
    obs, _ = env.reset(seed=0)
    for a in _sequence(sequence, 300):
        obs, r, te, tr, info = env.step(np.array([a], dtype=np.float32))
        assert obs.dtype == np.float32 and np.all(np.isfinite(obs))
        assert env.observation_space.contains(obs), obs
        assert math.isfinite(r)
        assert info["cost"] in (0.0, 1.0)
        assert 0.0 <= info["current_A"] <= env.unwrapped.config.I_max_A
        if te or tr:
            obs, _ = env.reset()
    if sequence == "all_min":  # no current: the wire never leaves ambient and never overheats
        assert env.unwrapped.book.ep_cost[0] == 0.0


def test_actions_outside_box_are_clipped():
    env = gym.make("sma_grip_env:SMAGrip-v0", **FAST).unwrapped  # skip the passive checker
    env.reset(seed=0)
    I_max = env.config.I_max_A
    _, _, _, _, info = env.step(np.array([5.0], dtype=np.float32))
    assert info["current_A"] == pytest.approx(I_max)
    _, _, _, _, info = env.step(np.array([-7.0]))
    assert info["current_A"] == 0.0
    _, _, _, _, info = env.step(np.array([0.0], dtype=np.float64))
    assert info["current_A"] == pytest.approx(0.5 * I_max)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_non_finite_action_raises(env_id, bad):
    env = gym.make(env_id, **FAST).unwrapped
    env.reset(seed=0)
    before = env.state
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad], dtype=np.float32))
    assert env.state is before  # nothing was advanced
    obs, *_ = env.step(np.array([0.0], dtype=np.float32))  # and the env still works
    assert np.all(np.isfinite(obs))


# ---------------------------------------------------------------- 7. task semantics
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_grip_cycles_metrics_and_termination(env_id):
    n_cycles, t_hold = 2, 0.4
    env = gym.make(env_id, n_cycles=n_cycles, t_hold_s=t_hold, **FAST)
    dt = env.unwrapped.config.dt_s
    obs, _ = env.reset(seed=0)
    cycles, costs, rewards = [], [], []
    for k in range(5000):
        obs, r, te, tr, info = env.step(close_then_release(obs))
        costs.append(info["cost"])
        rewards.append(r)
        assert info["episode_cost"] == pytest.approx(sum(costs), abs=1e-12)
        if "cycle" in info:
            cycles.append(info["cycle"])
        if te or tr:
            break
    assert te and not tr, "the episode must end by completing its cycles"
    assert len(cycles) == n_cycles
    for c in cycles:
        for key in CYCLE_KEYS:
            assert key in c and math.isfinite(c[key]), (key, c)
        for key in ("close_latency_s", "open_latency_s", "cycle_time_s", "peak_temperature_C", "energy_J",
                    "grip_force_N"):
            assert c[key] > 0, (key, c)
        assert c["time_above_T_max_s"] >= 0.0
        assert abs(c["cycle_time_s"] - (c["close_latency_s"] + t_hold + c["open_latency_s"])) <= dt + 1e-9
        assert 0.0 <= c["held_fraction"] <= 1.0
    em = info["episode_metrics"]
    assert em["cycles_completed"] == n_cycles
    assert em["episode_steps"] == len(costs)
    assert em["episode_cost"] == pytest.approx(sum(costs), abs=1e-12)
    assert em["episode_return"] == pytest.approx(sum(rewards), rel=1e-9, abs=1e-9)
    assert PHASE_NAMES[info["phase"]] == "done"


@pytest.mark.parametrize("randomization", [False, True], ids=["nominal", "randomized"])
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.slow
def test_cycle_energy_time_above_and_peak_recomputed(env_id, randomization):
    """energy_J = sum of i^2 R dt over the cycle (R from the pre-step xi; with a phase-dependent
    resistance, xi moves monotonically inside a step, so the integral lies between the sums
    with R(xi_pre) and R(xi_post)); time_above_T_max_s = dt * #cost steps; peak = max T."""
    env = gym.make(env_id, n_cycles=1, t_hold_s=1.5, randomization=randomization, **FAST)
    dt = env.unwrapped.config.dt_s
    obs, _ = env.reset(seed=4)
    task = env.unwrapped.task
    coil, th = task.preset.params.coil, task.preset.params.thermal

    def R(xi):
        return float(np.asarray(thermal.resistance_ohm(np.asarray(xi, dtype=float), coil, th)).reshape(-1)[0])

    e_pre = e_lo = e_hi = 0.0
    n_over, peak = 0, float(env.unwrapped.state.T_K[0]) - KELVIN_OFFSET
    for _ in range(5000):
        a = close_then_release(obs)
        if obs[HOLDING] > 0.5:
            a = np.array([1.0], dtype=np.float32)  # keep heating through the hold: overheats
        xi_pre = np.array(env.unwrapped.state.xi, dtype=float).copy()
        obs, r, te, tr, info = env.step(a)
        xi_post = np.array(env.unwrapped.state.xi, dtype=float).copy()
        i2dt = info["current_A"] ** 2 * dt
        e_pre += i2dt * R(xi_pre)
        e_lo += i2dt * min(R(xi_pre), R(xi_post))
        e_hi += i2dt * max(R(xi_pre), R(xi_post))
        n_over += info["cost"] == 1.0
        peak = max(peak, info["temperature_C"])
        if "cycle" in info:
            break
    c = info["cycle"]
    if th.resistance == "constant":
        assert c["energy_J"] == pytest.approx(e_pre, rel=1e-9)
    else:
        assert e_lo * (1 - 1e-9) <= c["energy_J"] <= e_hi * (1 + 1e-9), (e_lo, c["energy_J"], e_hi)
        assert c["energy_J"] == pytest.approx(e_pre, rel=2e-2)
    assert n_over > 0
    assert c["time_above_T_max_s"] == pytest.approx(n_over * dt, abs=1e-9)
    assert c["peak_temperature_C"] == pytest.approx(peak, abs=1e-9)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_cost_is_indicator_of_overheating(env_id):
    env = gym.make(env_id, **FAST)
    env.reset(seed=0)
    task = env.unwrapped.task
    assert task.T_max_K == pytest.approx(task.preset.params.kinetics.Af_K + 30.0)  # default T_max = Af + 30 K
    T_max_C = task.T_max_K - KELVIN_OFFSET
    rng = np.random.default_rng(0)
    seen = set()
    actions = np.concatenate([np.ones(200), -np.ones(100), rng.uniform(-1, 1, 200)])
    for a in actions:
        _, r, te, tr, info = env.step(np.array([a], dtype=np.float32))
        over = info["temperature_C"] > T_max_C
        assert info["cost"] == (1.0 if over else 0.0), (info["temperature_C"], T_max_C)
        seen.add(over)
        if te or tr:
            break
    assert seen == {True, False}, "the rollout must visit both sides of T_max"


def test_explicit_T_max_and_damage_termination():
    env = gym.make("sma_grip_env:SMAGripThesis-v0", T_max_C=100.0, T_damage_C=110.0, **FAST)
    env.reset(seed=0)
    assert env.unwrapped.task.T_max_K == pytest.approx(100.0 + KELVIN_OFFSET)
    assert env.unwrapped.task.T_damage_K == pytest.approx(110.0 + KELVIN_OFFSET)
    for _ in range(2000):
        _, r, te, tr, info = env.step(np.array([1.0], dtype=np.float32))
        if te or tr:
            break
    assert te and not tr
    assert info["temperature_C"] > 110.0
    assert info["cost"] == 1.0
    assert r < -env.unwrapped.config.reward.damage + 1.0  # the one-off damage penalty
    assert info["episode_metrics"]["cycles_completed"] == 0


# ---------------------------------------------------------------- 8. rendering
@pytest.mark.slow
def test_rgb_array_render_needs_no_display():
    code = (
        "import sys, numpy as np, gymnasium as gym\n"
        "env = gym.make('sma_grip_env:SMAGrip-v0', render_mode='rgb_array', scene='fast')\n"
        "env.reset(seed=0)\n"
        "f0 = env.render()\n"
        "for _ in range(60): env.step(np.ones(1, dtype=np.float32))\n"
        "f1 = env.render()\n"
        "import matplotlib\n"
        "print('FRAME', f1.ndim, f1.shape[-1], f1.dtype, int(f0.shape == f1.shape), int((f0 != f1).any()),"
        " matplotlib.get_backend().lower())\n"
        "env.close()\n"
    )
    res = run_python(code, drop_display=True)
    assert res.returncode == 0, res.stderr
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("FRAME")]
    assert line, res.stdout + res.stderr
    # (H, W, 3) uint8, same size each call, content follows the state, non-GUI backend
    assert line[0].split()[1:] == ["3", "3", "uint8", "1", "1", "agg"], line[0]


def test_rgb_array_render_in_process():
    env = gym.make("sma_grip_env:SMAGripThesis-v0", render_mode="rgb_array", **FAST)
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 0 and frame.shape[1] > 0
    env.close()
    assert env.unwrapped._renderer is None


@pytest.mark.slow
def test_no_render_mode_does_no_rendering_work():
    code = (
        "import sys, numpy as np, gymnasium as gym\n"
        "env = gym.make('sma_grip_env:SMAGrip-v0', scene='fast')\n"
        "env.reset(seed=0)\n"
        "for _ in range(20): env.step(np.ones(1, dtype=np.float32))\n"
        "print('RENDERER', env.unwrapped._renderer is None, 'matplotlib' in sys.modules)\n"
    )
    res = run_python(code)
    assert res.returncode == 0, res.stderr
    # no renderer built, and matplotlib not even imported (it is loaded lazily by render())
    assert "RENDERER True False" in res.stdout, res.stdout + res.stderr
    env = gym.make("sma_grip_env:SMAGrip-v0", **FAST)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(1, dtype=np.float32))
    assert env.unwrapped._renderer is None


@pytest.mark.parametrize("dt_s", [0.02, 0.04, 0.03, 0.01])
def test_render_fps_matches_dt(dt_s):
    env = gym.make("sma_grip_env:SMAGrip-v0", dt_s=dt_s, **FAST)
    assert env.metadata["render_fps"] == round(1.0 / dt_s)
    assert env.unwrapped.metadata["render_fps"] == round(1.0 / dt_s)
    assert SMAGripEnv.metadata["render_fps"] == 50  # the class attribute is not mutated


def test_invalid_render_mode_raises():
    with pytest.raises(ValueError, match="render_mode"):
        SMAGripEnv(render_mode="ansi", **FAST)


# ---------------------------------------------------------------- 9. short PPO runs
def _ppo(env, **kw):
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu", verbose=0, **kw)
    model.learn(256)
    return model


@pytest.mark.slow
def test_ppo_on_single_env():
    env = gym.make("sma_grip_env:SMAGrip-v0", max_episode_s=0.5, **FAST)  # 25-step episodes
    model = _ppo(env)
    assert len(model.ep_info_buffer) > 0
    ep = model.ep_info_buffer[-1]
    assert ep["l"] == 25 and math.isfinite(ep["r"])


def test_ppo_on_single_env_with_vecnormalize():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: Monitor(gym.make("sma_grip_env:SMAGripThesis-v0", max_episode_s=0.5,
                                                                **FAST))]))
    model = _ppo(venv)
    assert len(model.ep_info_buffer) > 0
    assert venv.obs_rms.count > 256
    assert np.all(np.isfinite(venv.obs_rms.mean)) and np.all(np.isfinite(venv.obs_rms.var))


# ---------------------------------------------------------------- 10. bad arguments
BAD_KWARGS = [
    ({"foo": 1}, "unknown env argument"),
    ({"dt_s": 0.0}, "dt_s"),
    ({"dt_s": -0.02}, "dt_s"),
    ({"dt_s": float("nan")}, "dt_s"),
    ({"I_max_A": 0.0}, "I_max_A"),
    ({"max_episode_s": 0.0}, "max_episode_s"),
    ({"t_hold_s": -1.0}, "t_hold_s"),
    ({"n_cycles": 0}, "n_cycles"),
    ({"n_cycles": 1.5}, "n_cycles"),
    ({"open_fraction": 0.85}, "thresholds"),
    ({"closed_fraction": 0.7}, "thresholds"),
    ({"hold_fraction": 0.4}, "thresholds"),
    ({"closed_fraction": 1.0}, "closed_fraction"),
    ({"scene": "nope"}, "unknown scene"),
    ({"preset": "nope"}, "unknown preset"),
    ({"T_max_C": 20.0}, "T_max"),
    ({"T_max_C": 150.0, "T_damage_C": 140.0}, "T_damage"),
    ({"reward": {"bogus": 1.0}}, "unknown reward"),
    ({"randomization": {"bogus": (0, 1)}}, "unknown randomization"),
]


@pytest.mark.parametrize("kwargs, match", BAD_KWARGS, ids=[next(iter(k)) + "=" + repr(next(iter(k.values())))
                                                            for k, _ in BAD_KWARGS])
def test_bad_arguments_raise_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SMAGripEnv(**kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make("sma_grip_env:SMAGrip-v0", **kwargs)


def test_discounted_shaping_telescopes_with_shaping_gamma():
    """Ng et al. (1999): with F = gamma phi' - phi, the discounted sum of the shaping over an
    episode is gamma^T phi_T - phi_0 whatever the policy (so it cannot change which policy is
    optimal). Only the shaping is on here; the potential comes from the public wrapper."""
    from sma_grip_env import system as S
    from sma_grip_env.envs import task as tk

    g = 0.99
    env = gym.make("sma_grip_env:SMAGrip-v0", n_cycles=1, t_hold_s=0.2, max_episode_s=6.0,
                   reward=dict(time=0.0, overheat=0.0, not_held=0.0, damage=0.0, shaping=1.0,
                               shaping_thermal=1.0, shaping_gamma=g))
    inner = env.unwrapped
    rng = np.random.default_rng(3)

    def phi():
        b, st, task = inner.book, inner.state, inner.task
        ex = S.fg.tendon_excursion(S.fg.theta_from_q(st.q), task.model.finger)
        return float(tk.potential(b.phase, b.cycle, ex, st.T_K, task)[0])

    env.reset(seed=0)
    phi0, total, k = phi(), 0.0, 0
    while True:
        a = np.array([1.0 if k < 60 else rng.uniform(-1, 0.2)], dtype=np.float32)
        _, r, te, tr, _ = env.step(a)
        total += g**k * r
        k += 1
        if te or tr:
            break
    assert k > 100
    assert total == pytest.approx(g**k * phi() - phi0, rel=1e-9, abs=1e-9)
    with pytest.raises(Exception, match="shaping_gamma"):
        gym.make("sma_grip_env:SMAGrip-v0", reward=dict(shaping_gamma=1.5))


def _branch_returns(gamma, branch_cycle, branch_phase, lingerers, **kw):
    """Discounted returns (agent discount ``gamma``) from the first step of ``branch_phase`` in
    cycle ``branch_cycle`` of the tuned thermostat's episode: finishing with the thermostat,
    and each lingering policy (never completing the episode); also every reward of the live
    steps. The rewards do not depend on ``gamma``: each branch's are simulated once
    (:func:`_branch_rewards`) and discounted here."""
    key = (branch_cycle, branch_phase, tuple(lingerers))
    if kw or key not in _BRANCHES:
        branches = _branch_rewards(branch_cycle, branch_phase, lingerers, **kw)
        if kw:
            return _discounted(gamma, branches)
        _BRANCHES[key] = branches
    return _discounted(gamma, _BRANCHES[key])


_BRANCHES: dict = {}


def _discounted(gamma, branches):
    returns, steps = {}, {}
    for name, rewards in branches.items():
        G = 0.0
        for k, r in enumerate(rewards):
            G += gamma**k * r
        returns[name], steps[name] = G, len(rewards)
    return returns, np.concatenate(list(branches.values())), steps


def _branch_rewards(branch_cycle, branch_phase, lingerers, **kw):
    """Every reward from the first step of ``branch_phase`` in cycle ``branch_cycle`` of the
    tuned thermostat's episode to the episode's end, per branch: finishing with the thermostat
    (``"finish"``) and each lingering policy (asserted never to complete the episode). The env
    is deterministic and pickles, so every branch starts from the same state."""
    from sma_grip_env.controllers import make_controller

    env = gym.make("sma_grip_env:SMAGrip-v0", **kw)
    ctrl = make_controller("thermostat-tuned").reset(env)
    obs, _ = env.reset(seed=0)
    cycles, phase = 0, 0
    while not (cycles == branch_cycle and PHASE_NAMES[phase] == branch_phase):
        obs, _, _, _, info = env.step(ctrl.act(obs))
        phase, cycles = info["phase"], cycles + ("cycle" in info)
    snap = pickle.dumps((env, ctrl, obs))
    branches = {}
    for name, policy in [("finish", None), *lingerers.items()]:
        env, ctrl, obs = pickle.loads(snap)
        rewards = []
        while True:
            a = ctrl.act(obs) if policy is None else policy(obs)
            obs, r, te, tr, info = env.step(a)
            rewards.append(r)
            if te or tr:
                break
        finished = info["episode_metrics"]["cycles_completed"] == env.unwrapped.config.n_cycles
        assert finished == (policy is None), name
        branches[name] = np.array(rewards)
    return branches


def _hover(target):
    """Proportional current on closure progress: keeps the finger near ``target`` (between the
    open and closed thresholds), so the cycle never completes."""
    from sma_grip_env.controllers.base import OBS_PROGRESS

    return lambda obs: np.array([np.clip(-1.0 + 8.0 * (target - obs[OBS_PROGRESS]), -1.0, 0.2)], dtype=np.float32)


LINGER = {"off": lambda obs: np.array([-1.0], dtype=np.float32), "hover 0.95": _hover(0.95), "hover 0.7": _hover(0.7)}


@pytest.mark.xdist_group("linger")     # one worker simulates the branches once for every gamma
@pytest.mark.parametrize("gamma", [0.9, 0.99, 0.998, 1.0])
def test_default_reward_never_pays_for_lingering(gamma):
    """Issue 18: the registered env's reward is right for an agent with any discount. From the
    start of the last cycle's grip and of its release, the discounted return of finishing is
    above that of never finishing (no current; hovering short of closed; hovering half open),
    and no live step pays (every reward <= -time * dt: nothing but the end stops the cost)."""
    env = gym.make("sma_grip_env:SMAGrip-v0")
    w, dt = env.unwrapped.config.reward, env.unwrapped.config.dt_s
    assert (w.shaping, w.shaping_thermal) == (0.0, 0.0)         # shaping is an opt-in
    for phase, lingerers in (("closing", LINGER), ("opening", {"hover 0.65": _hover(0.65), "hover 0.8": _hover(0.8)})):
        returns, rewards, steps = _branch_returns(gamma, 2, phase, lingerers)
        # the margin is time * dt * gamma^T_finish (1 - gamma^(T_linger - T_finish)) / (1 - gamma):
        # strictly positive, and representable in floats where gamma^T_finish is
        strict = gamma ** steps["finish"] > 1e-9
        for name in lingerers:
            assert returns[name] < returns["finish"] if strict else returns[name] <= returns["finish"], \
                (phase, name, returns)
        assert rewards.max() <= -w.time * dt + 1e-12


def test_shaping_is_an_opt_in_with_the_agents_discount():
    """Shaping without saying the agent's discount is refused (the trap of issue 18); with it,
    the shaped reward pays on some steps (so the bound checked above is not vacuous)."""
    for reward in ({"shaping": 1.0}, {"shaping_thermal": 0.5}):
        with pytest.raises(ValueError, match="shaping_gamma"):
            gym.make("sma_grip_env:SMAGrip-v0", reward=reward)
    shaped = {"reward": {"shaping": 1.0, "shaping_thermal": 1.0, "shaping_gamma": 0.99}}
    _, rewards, _ = _branch_returns(0.99, 2, "closing", {}, **shaped)
    assert rewards.max() > 0.0


@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_randomized_task_reuses_the_stroke_exactly(preset):
    """A randomized reset reuses the nominal stroke and packed shared parameters (the draw
    touches thermal and kinetic parameters only); compiled from scratch, the same draw gives
    bit-identical thresholds, model tuples and packed arrays (issue 13: resets <= 2x nominal)."""
    from sma_grip_env.envs import kernel as K
    from sma_grip_env.envs import task as tk

    cfg = tk.TaskConfig.from_kwargs(preset=preset, randomization=True)
    base = tk.compile_task(cfg)
    rng = np.random.default_rng(3)
    for _ in range(4):
        pre, _ = tk.sample_preset(base.preset, cfg.randomization, rng)
        fast, full = tk.compile_task(cfg, pre, limits_from=base), tk.compile_task(cfg, pre)
        assert fast.model.finger is base.model.finger  # the fast path was taken
        for f in ("excursion_open_m", "excursion_full_m", "closed_m", "hold_m", "open_m"):
            assert getattr(fast, f) == getattr(full, f), f
        assert fast.model.linear_thermal == full.model.linear_thermal and fast.model.params == full.model.params
        for block in ("thermal", "kinetics"):
            a, b = getattr(fast.model, block), getattr(full.model, block)
            assert all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(a, b)), block
        # the shared row holds the nominal constraint (limits_from) and the same finger/thresholds
        assert (fast.T_max_K, fast.T_damage_K) == (base.T_max_K, base.T_damage_K) != (full.T_max_K, full.T_damage_K)
        assert np.array_equal(K.pack_shared(fast), K.pack_shared(base._replace(model=full.model)))
        assert np.array_equal(K.pack_env(fast.model.thermal, fast.model.kinetics),
                              K.pack_env(full.model.thermal, full.model.kinetics))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_cached_resets_are_the_solved_ones(env_id):
    """A nominal reset writes the cached initial state (``core.Params.nominal_initial``) and a
    randomized one reuses its equilibrium when the draw's xi is the nominal one: both equal, bit
    for bit, the state that ``system.initial_state`` solves from scratch (the nominal model, and
    the draw's compiled randomized task), and the rows after a step equal ``initial_temperature_C``
    at ambient (a reset that bypasses the cache)."""
    from sma_grip_env import system as S

    env = gym.make(env_id)
    u = env.unwrapped
    env.reset(seed=0)
    ref = S.initial_state(u.task.model, (1,))
    for name in ref._fields:
        np.testing.assert_array_equal(getattr(u.state, name).reshape(-1), np.asarray(getattr(ref, name)).reshape(-1))
    a = np.array([0.4], np.float32)
    out1 = env.step(a)
    T_amb_C = u.task.preset.params.thermal.T_amb_K - KELVIN_OFFSET
    env.reset(options={"initial_temperature_C": T_amb_C})
    out2 = env.step(a)
    np.testing.assert_array_equal(out1[0], out2[0])
    assert out1[1] == out2[1]
    renv = gym.make(env_id, randomization=True)
    ru = renv.unwrapped
    for seed in range(4):
        renv.reset(seed=seed)
        ref = S.initial_state(ru.task.model, (1,))  # the draw's own compiled model
        for name in ref._fields:
            np.testing.assert_array_equal(getattr(ru.state, name).reshape(-1), np.asarray(getattr(ref, name)).reshape(-1))


def test_single_env_step_outputs_are_the_kernel_row():
    """``kernel.env_step_single`` hands the single env its outputs as scalars: the same values
    the kernel wrote into the output row (reward, flags, cost, current, temperature, phase)."""
    from sma_grip_env.envs import kernel as K
    from sma_grip_env.envs import task as tk

    env = gym.make("sma_grip_env:SMAGrip-v0", **FAST)
    env.reset(seed=0)
    u = env.unwrapped
    for k in range(300):
        obs, r, term, trunc, info = env.step(np.array([1.0 if k < 150 else -1.0], np.float32))
        o = u._buf.out[0]
        assert type(r) is float and r == o[tk.O_REWARD]
        assert (term, trunc) == (bool(o[tk.O_TERMINATED] > 0.5), bool(o[tk.O_TRUNCATED] > 0.5))
        assert info["cost"] == o[tk.O_COST] and info["episode_cost"] == o[tk.O_EPISODE_COST]
        assert info["current_A"] == o[tk.O_CURRENT] and info["temperature_C"] == o[tk.O_TEMPERATURE_C]
        assert info["phase"] == int(o[tk.O_PHASE])
        np.testing.assert_array_equal(obs, u._buf.obs[0])
        assert obs is not u._obs0
