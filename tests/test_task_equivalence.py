"""The compiled env step reproduces the env as it was before the task bookkeeping and the
observation moved into compiled code.

1. End to end: ``tests/data/env_reference.npz`` holds trajectories recorded with the
   former numpy implementation (``scripts/record_env_reference.py``): the envs, replayed
   with the recorded actions, give the same observations, rewards, termination and infos.
2. Bookkeeping alone, against the former numpy code kept below as a reference
   (:func:`reference_advance`, :func:`reference_observe`): whatever the physics, the
   compiled :func:`~sma_grip_env.envs.task.advance` and observation agree with it on the
   states the env visits.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from sma_grip_env import system as S
from sma_grip_env.envs import task as tk
from sma_grip_env.envs.grip_env import SMAGripEnv
from sma_grip_env.envs.observation import OBS_HIGH, OBS_LOW, observe
from sma_grip_env.envs.vector_env import SMAGripVectorEnv
from sma_grip_env.params import KELVIN_OFFSET

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import record_env_reference as rec  # noqa: E402

DATA = np.load(ROOT / "tests" / "data" / "env_reference.npz")
# float rounding only: the compiled code evaluates the same expressions in the same order
RTOL, ATOL = 1e-9, 1e-9


def _compare(name: str, rows: list[dict[str, np.ndarray]]) -> int:
    """Compare replayed rows with the recorded ones; returns the number of values compared."""
    store: dict[str, np.ndarray] = {}
    rec.pack(name, rows, store)
    want = {k: DATA[k] for k in DATA.files if k.startswith(name + "/")}
    assert sorted(store) == sorted(want), set(store) ^ set(want)
    n = 0
    for k, v in want.items():
        got = store[k]
        assert got.shape == v.shape, k
        if k.endswith("#mask"):
            np.testing.assert_array_equal(got, v, err_msg=k)
        elif k.endswith("/obs") or "final_obs" in k:
            np.testing.assert_allclose(got, v, rtol=1e-6, atol=1e-6, equal_nan=True, err_msg=k)
        else:
            np.testing.assert_allclose(got, v, rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=k)
        n += int(np.sum(np.isfinite(v)))
    return n


def _replay_single(kw, options, seed, actions, resets):
    env = SMAGripEnv(**kw)
    obs, info = env.reset(seed=seed, options=options)
    rows = [{"reset": 1.0, "obs": obs, **rec.flatten(info)}]
    for k in range(1, len(actions)):
        if resets[k]:
            obs, info = env.reset(options=options)
            rows.append({"reset": 1.0, "obs": obs, **rec.flatten(info)})
            continue
        a = actions[k].astype(np.float32)
        obs, r, te, tr, info = env.step(a)
        assert isinstance(r, float) and isinstance(te, bool) and isinstance(tr, bool)
        rows.append({"action": a, "obs": obs, "reward": r, "terminated": te, "truncated": tr, **rec.flatten(info)})
    return rows


@pytest.mark.parametrize("name", sorted(rec.SINGLE))
def test_single_env_reproduces_recorded_trajectory(name):
    kw, options, _, seed = rec.SINGLE[name]
    actions, resets = DATA[f"{name}/action"], DATA[f"{name}/reset#mask"]
    assert _compare(name, _replay_single(kw, options, seed, actions, resets)) > 1000


@pytest.mark.parametrize("name", sorted(rec.VECTOR))
def test_vector_env_reproduces_recorded_trajectory(name):
    kw, n_envs, _, seed = rec.VECTOR[name]
    venv = SMAGripVectorEnv(num_envs=n_envs, **kw)
    obs, info = venv.reset(seed=seed)
    rows = [{"reset": 1.0, "obs": obs, **rec.flatten(info)}]
    for a in DATA[f"{name}/action"][1:]:
        a = a.astype(np.float32)
        obs, r, te, tr, info = venv.step(a)
        rows.append({"action": a, "obs": obs, "reward": r, "terminated": te, "truncated": tr, **rec.flatten(info)})
    assert _compare(name, rows) > 1000


def test_reference_data_covers_the_task_paths():
    """The recording has completed cycles, n_cycles and damage terminations, truncations, cost."""
    cycles = sum(int(DATA[k].sum()) for k in DATA.files if k.endswith("/cycle/cycle_time_s#mask"))
    term = sum(int(np.nansum(DATA[k])) for k in DATA.files if k.endswith("/terminated"))
    trunc = sum(int(np.nansum(DATA[k])) for k in DATA.files if k.endswith("/truncated"))
    cost = sum(float(np.nansum(DATA[k])) for k in DATA.files if k.endswith("/cost"))
    assert cycles >= 10 and term >= 5 and trunc >= 10 and cost > 10


# ---------------------------------------------------------------- the former numpy code
def reference_potential(phase, cycle, excursion_m, T_K, task):
    w = task.config.reward
    p = np.clip((excursion_m - task.excursion_open_m) / (task.closed_m - task.excursion_open_m), -0.5, 1.5)
    warm = np.clip((T_K - task.warm_from_K) / (task.warm_to_K - task.warm_from_K), 0.0, 1.0)
    u = w.shaping * p + w.shaping_thermal * warm
    C = 2.0 * (w.shaping + w.shaping_thermal)
    base = C * cycle
    return np.where(phase == tk.DONE, C * (task.config.n_cycles + 1),
                    np.where(phase == tk.OPENING, base + C - u, base + u))


def reference_advance(book, prev_state, state, joule, task, dt):
    cfg, w = task.config, task.config.reward
    fm = task.model.finger
    ex_prev = S.fg.tendon_excursion(S.fg.theta_from_q(prev_state.q), fm)
    ex = S.fg.tendon_excursion(S.fg.theta_from_q(state.q), fm)
    F, _ = S.tendon(ex, state.xi, task.model)  # the coil's force through the tendon (docs/model.md §2.4)
    T = state.T_K
    over = T > task.T_max_K
    cost = over.astype(float)
    phase = book.phase
    active = phase != tk.DONE
    t_phase = book.t_phase + dt
    t_cycle = book.t_cycle + dt
    peak = np.maximum(book.peak_T, T)
    t_above = book.t_above + over * dt
    energy = book.energy + joule
    holding = phase == tk.HOLDING
    closed_now = ex >= task.hold_m
    hold_force = book.hold_force + np.where(holding, F * dt, 0.0)
    hold_time = book.hold_time + np.where(holding, dt, 0.0)
    held_closed = book.held_closed + np.where(holding & closed_now, dt, 0.0)
    new_phase = phase.copy()
    to_hold = (phase == tk.CLOSING) & (ex >= task.closed_m)
    to_open = holding & (t_phase >= cfg.t_hold_s - 1e-9)
    opened = (phase == tk.OPENING) & (ex <= task.open_m)
    close_latency = np.where(to_hold, t_cycle, book.close_latency)
    new_phase[to_hold] = tk.HOLDING
    new_phase[to_open] = tk.OPENING
    cycle = book.cycle + opened
    last = opened & (cycle >= cfg.n_cycles)
    new_phase[opened] = tk.CLOSING
    new_phase[last] = tk.DONE
    t_phase = np.where(new_phase != phase, 0.0, t_phase)
    metrics = {
        "close_latency_s": close_latency.copy(), "open_latency_s": book.t_phase + dt, "cycle_time_s": t_cycle.copy(),
        "peak_temperature_C": peak - KELVIN_OFFSET, "time_above_T_max_s": t_above.copy(), "energy_J": energy.copy(),
        "grip_force_N": np.where(hold_time > 0, hold_force / np.maximum(hold_time, 1e-12), np.nan),
        "held_fraction": np.where(hold_time > 0, held_closed / np.maximum(hold_time, 1e-12), np.nan)}
    t_cycle = np.where(opened, 0.0, t_cycle)
    close_latency = np.where(opened, np.nan, close_latency)
    peak = np.where(opened, T, peak)
    zero = lambda a: np.where(opened, 0.0, a)  # noqa: E731
    t_above, energy, hold_force, hold_time, held_closed = map(zero, (t_above, energy, hold_force, hold_time, held_closed))
    damaged = T > task.T_damage_K
    terminated = last | damaged
    phi0 = reference_potential(phase, book.cycle, ex_prev, prev_state.T_K, task)
    phi1 = reference_potential(new_phase, cycle, ex, T, task)
    reward = -(w.time * dt + w.overheat * dt * np.maximum(T - task.T_max_K, 0.0) / 10.0
               + w.not_held * dt * (holding & ~closed_now) + w.energy * joule)
    reward = reward + (w.shaping_gamma * phi1 - phi0) - (w.damage + w.time * cfg.max_episode_s) * damaged
    reward = np.where(active, reward, 0.0)
    book = tk.Book(phase=new_phase, t_phase=t_phase, cycle=cycle, t_cycle=t_cycle, close_latency=close_latency,
                   peak_T=peak, t_above=t_above, energy=energy, hold_force=hold_force, hold_time=hold_time,
                   held_closed=held_closed, ep_cost=book.ep_cost + cost, ep_return=book.ep_return + reward,
                   ep_steps=book.ep_steps + 1)
    return book, reward, cost, terminated, opened, metrics


def reference_observe(state, book, task):
    fm = task.model.finger
    theta = S.fg.theta_from_q(state.q)
    thd = S.fg.theta_from_q(state.qd)
    ex = S.fg.tendon_excursion(theta, fm)
    F, _ = S.tendon(ex, state.xi, task.model)  # the coil's force through the tendon (docs/model.md §2.4)
    grip = ((book.phase == tk.CLOSING) | (book.phase == tk.HOLDING)).astype(float)
    prog = (ex - task.excursion_open_m) / (task.closed_m - task.excursion_open_m)
    cols = [state.T_K - KELVIN_OFFSET, state.xi, theta[..., 0], theta[..., 1], theta[..., 2], F, grip,
            book.t_phase, (book.phase == tk.HOLDING).astype(float), prog, thd[..., 0], thd[..., 1], thd[..., 2]]
    obs = np.stack(np.broadcast_arrays(*cols), axis=-1).astype(np.float32)
    return np.clip(obs, OBS_LOW, OBS_HIGH)


def _snapshot(state):
    return S.State(*(np.array(a, dtype=float, copy=True) for a in state))


@pytest.mark.parametrize("preset,randomization,n_envs,n_cycles,k_damage",
                         [("default", False, 3, 6, 1800), ("thesis", True, 4, 4, 250)])
@pytest.mark.slow
def test_compiled_bookkeeping_matches_numpy_reference(preset, randomization, n_envs, n_cycles, k_damage):
    """Step the vector env; on every step feed the states it visits to the reference and to
    task.advance / observation.observe, and compare with the env's own outputs."""
    kw = dict(preset=preset, scene="fast", n_cycles=n_cycles, t_hold_s=0.2, max_episode_s=1e3, T_max_C=100.0,
              T_damage_C=125.0, randomization=randomization,
              reward=dict(energy=0.2, shaping=0.7, shaping_thermal=1.3, not_held=3.0, shaping_gamma=0.997))
    venv = SMAGripVectorEnv(num_envs=n_envs, **kw)
    venv.reset(seed=5)
    task = venv.task
    dt = venv.config.dt_s
    ref_book = tk.Book(*(np.array(a, copy=True) for a in venv.book))
    rng = np.random.default_rng(0)
    seen = {"cycles": 0, "phases": set(), "over": 0, "damaged": 0}
    for k in range(2500):
        prev = _snapshot(venv.state)
        phase = ref_book.phase
        grip = (phase == tk.CLOSING) | (phase == tk.HOLDING)
        a = np.where(grip, np.where(prev.T_K < 368.0 + 20 * rng.uniform(size=n_envs), 1.0, -1.0), -1.0)
        # random actions while gripping only: the calibrated wire kept warm by them never reopens
        a = np.where(grip & (rng.uniform(size=n_envs) < 0.15), rng.uniform(-1.3, 1.3, size=n_envs), a)
        if k > k_damage:
            a[0] = 1.0  # up to the damage temperature
        book_in = tk.Book(*(np.array(x, copy=True) for x in venv.book))
        obs, r, te, tr, info = venv.step(a[:, None].astype(np.float32))
        # the env's physics is system.step_with_energy's (which also gives the step's joule)
        new, joule = S.step_with_energy(prev, info["current_A"], dt, task.model)
        ref_book, rr, cc, tt, done, met = reference_advance(book_in, prev, new, joule, task, dt)
        np.testing.assert_allclose(r, rr, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(te, tt)
        np.testing.assert_array_equal(info["cost"], cc)
        seen["damaged"] += int(np.sum(tt & (new.T_K > task.T_damage_K)))
        if np.any(te | tr):
            break
        for x, y in zip(venv.state, new):
            np.testing.assert_array_equal(x, y)
        got = tk.advance(book_in, prev, new, joule, task, dt)
        for x, y in zip(got[0], ref_book):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, equal_nan=True)
        for x, y in zip(got[1:5], (rr, cc, tt, done)):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
        for key in tk.METRICS:
            np.testing.assert_allclose(got[5][key][done], met[key][done], rtol=1e-12, atol=1e-12, err_msg=key)
            if np.any(done):
                np.testing.assert_allclose(info["cycle"][key][done], met[key][done], rtol=1e-12, atol=1e-12)
        for x, y in zip(venv.book, ref_book):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, equal_nan=True)
        want_obs = reference_observe(new, ref_book, task)
        np.testing.assert_array_equal(obs, want_obs)
        np.testing.assert_array_equal(observe(new, ref_book, task), want_obs)
        seen["cycles"] += int(done.sum())
        seen["phases"] |= set(ref_book.phase.tolist())
        seen["over"] += int(cc.sum())
        ref_book = tk.Book(*(np.array(x, copy=True) for x in venv.book))
    assert seen["cycles"] >= 2 and seen["phases"] >= {tk.CLOSING, tk.HOLDING, tk.OPENING} and seen["over"] > 0
    assert seen["damaged"] >= 1


def test_potential_and_progress_wrappers_match_reference():
    task = tk.compile_task(tk.TaskConfig(reward=tk.RewardWeights(shaping=0.3, shaping_thermal=1.7, shaping_gamma=1.0)))
    rng = np.random.default_rng(1)
    n = 500
    phase = rng.integers(0, 4, n)
    cycle = rng.integers(0, 3, n)
    ex = rng.uniform(task.excursion_open_m - 0.01, task.excursion_full_m + 0.01, n)
    T = rng.uniform(280.0, 420.0, n)
    np.testing.assert_allclose(tk.potential(phase, cycle, ex, T, task), reference_potential(phase, cycle, ex, T, task),
                               rtol=1e-14, atol=1e-14)
    prog = (ex - task.excursion_open_m) / (task.closed_m - task.excursion_open_m)
    np.testing.assert_allclose(tk.progress(ex, task), prog, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(tk.grip_command(phase), (phase == tk.CLOSING) | (phase == tk.HOLDING))
