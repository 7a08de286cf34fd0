"""Tests of the native vector env (SMAGripVectorEnv), its SB3 adapter, and the standard
Gymnasium vector wrappers (make_vec, AsyncVectorEnv with spawn)."""

from __future__ import annotations

import functools
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sma_grip_env  # noqa: F401
from conftest import make_registered_env
from sma_grip_env.envs.grip_env import SMAGripEnv
from sma_grip_env.envs.vector_env import SMAGripVectorEnv, add_infos

RTOL = ATOL = 1e-6
# Temperatures chosen so that, in a short episode, the full-current sub-env hits the
# damage temperature (termination) while the others run into max_episode_s (truncation),
# i.e. episode boundaries fall on different steps for different sub-envs. T_max_C and
# T_damage_C are given explicitly (see test_vector_randomized_default_T_max_matches_single
# for the default T_max = Af + 30 K).
# (Af is 90 degC in thesis, 98 degC in default; randomization shifts it by up to 3 K.)
SHORT = {"thesis": {"T_max_C": 95.0, "T_damage_C": 105.0, "max_episode_s": 1.5},
         "default": {"T_max_C": 102.0, "T_damage_C": 106.0, "max_episode_s": 2.4}}


def _kwargs(preset, randomization, **extra):
    kw = dict(preset=preset, scene="fast", n_cycles=1, t_hold_s=0.2, randomization=randomization)
    kw.update(SHORT[preset])
    kw.update(extra)
    return kw


def _actions(rng, n_envs):
    """Sub-env 0 full current, 1 uniform random, 2 zero current, others random."""
    a = rng.uniform(-1.0, 1.0, size=(n_envs, 1)).astype(np.float32)
    a[0] = 1.0
    if n_envs > 2:
        a[2] = -1.0
    return a


def _close(x, y):
    return np.allclose(x, y, rtol=RTOL, atol=ATOL)


def compare_with_single_envs(preset, randomization, n_envs=3, seed=100, n_steps=300, check_reward_cost=True):
    """Step SMAGripVectorEnv and n independent SMAGripEnv with the same actions; returns boundary count."""
    kw = _kwargs(preset, randomization)
    venv = SMAGripVectorEnv(num_envs=n_envs, **kw)
    envs = [SMAGripEnv(**kw) for _ in range(n_envs)]
    vobs, vinfo = venv.reset(seed=seed)
    assert vobs.shape == (n_envs, 13) and vobs.dtype == np.float32
    for i, e in enumerate(envs):
        obs, info = e.reset(seed=seed + i)
        assert _close(vobs[i], obs), (i, vobs[i], obs)
        if randomization:
            for k, v in info["sampled_parameters"].items():
                assert vinfo["sampled_parameters"][k][i] == pytest.approx(v, rel=1e-15), k
        else:
            assert "sampled_parameters" not in vinfo and info == {}
    rng = np.random.default_rng(seed)
    boundaries = {"terminated": 0, "truncated": 0, "mixed_steps": 0}
    for step in range(n_steps):
        a = _actions(rng, n_envs)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(a)
        assert vobs.shape == (n_envs, 13) and vobs.dtype == np.float32
        assert vrew.shape == (n_envs,) and vterm.dtype == bool and vtrunc.dtype == bool
        assert venv.observation_space.contains(vobs)
        done = vterm | vtrunc
        if done.any() and not done.all():
            boundaries["mixed_steps"] += 1
        if not done.any():
            assert not np.any(vinfo.get("_final_obs", np.zeros(n_envs, bool)))
        for i, e in enumerate(envs):
            obs, rew, term, trunc, info = e.step(a[i])
            where = f"step {step} env {i}"
            assert vterm[i] == term and vtrunc[i] == trunc, where
            if check_reward_cost:
                assert _close(vrew[i], rew), (where, vrew[i], rew)
                assert vinfo["cost"][i] == info["cost"], where
                assert _close(vinfo["episode_cost"][i], info["episode_cost"]), where
            assert vinfo["current_A"][i] == info["current_A"], where
            assert _close(vinfo["temperature_C"][i], info["temperature_C"]), where
            if "cycle" in info:
                assert vinfo["_cycle"][i], where
                for k, v in info["cycle"].items():
                    assert _close(vinfo["cycle"][k][i], v), (where, k)
            if term or trunc:
                boundaries["terminated" if term else "truncated"] += 1
                # SAME_STEP: the finished episode's last obs and info are in final_obs/final_info
                assert vinfo["_final_obs"][i] and vinfo["_final_info"][i], where
                assert _close(vinfo["final_obs"][i], obs), (where, vinfo["final_obs"][i], obs)
                fi = vinfo["final_info"]
                for k, v in info["episode_metrics"].items():
                    assert _close(fi["episode_metrics"][k][i], v), (where, k)
                if check_reward_cost:
                    assert fi["cost"][i] == info["cost"], where
                # ... and the returned obs is the first obs of the next episode, the one a
                # single env gives on reset() with its continuing RNG
                obs, info = e.reset()
                assert _close(vobs[i], obs), (where, "after autoreset", vobs[i], obs)
            else:
                assert not vinfo.get("_final_obs", np.zeros(n_envs, bool))[i], where
                assert _close(vobs[i], obs), (where, vobs[i], obs, np.abs(vobs[i] - obs).max())
    return boundaries


@pytest.mark.parametrize("randomization", [False, True], ids=["nominal", "randomized"])
@pytest.mark.parametrize("preset", ["thesis", "default"])
def test_vector_env_equals_single_envs(preset, randomization):
    b = compare_with_single_envs(preset, randomization)
    # the run must actually exercise both kinds of episode end, on different steps
    assert b["terminated"] >= 2 and b["truncated"] >= 2 and b["mixed_steps"] >= 1, b


def test_vector_randomized_default_T_max_matches_single():
    """Randomized wires keep the nominal T_max/T_damage in both envs (the constraint is fixed)."""
    kw = dict(preset="thesis", scene="fast", randomization=True, max_episode_s=3.0)
    n, seed = 3, 10
    venv = SMAGripVectorEnv(num_envs=n, **kw)
    envs = [SMAGripEnv(**kw) for _ in range(n)]
    venv.reset(seed=seed)
    for i, e in enumerate(envs):
        e.reset(seed=seed + i)
    for _ in range(120):  # full current: every wire heats through its T_max
        _, vrew, _, _, vinfo = venv.step(np.ones((n, 1), dtype=np.float32))
        for i, e in enumerate(envs):
            _, rew, _, _, info = e.step(np.ones(1, dtype=np.float32))
            assert vinfo["cost"][i] == info["cost"]
            assert _close(vrew[i], rew)


def _one_episode_pair(randomization, n_steps):
    kw = dict(preset="thesis", scene="fast", max_episode_s=n_steps * 0.02, randomization=randomization)
    venv, single = SMAGripVectorEnv(num_envs=1, **kw), SMAGripEnv(**kw)
    venv.reset(seed=1)
    single.reset(seed=1)
    for _ in range(n_steps):
        out_v = venv.step(np.ones((1, 1), dtype=np.float32))
        out_s = single.step(np.ones(1, dtype=np.float32))
    assert out_v[3][0] and out_s[3]
    return venv, single, out_v, out_s


def test_vector_final_info_is_the_single_env_last_info():
    _, _, (_, _, _, _, vinfo), (_, _, _, _, info) = _one_episode_pair(False, 5)
    fi = vinfo["final_info"]
    assert set(info) <= {k for k in fi if not k.startswith("_")}
    for k, v in info.items():
        if not isinstance(v, (dict, str)):
            assert _close(fi[k][0], v), k


def test_vector_autoreset_reports_sampled_parameters():
    venv, single, (_, _, _, _, vinfo), _ = _one_episode_pair(True, 5)
    _, info = single.reset()
    assert "sampled_parameters" in vinfo
    for k, v in info["sampled_parameters"].items():
        assert vinfo["sampled_parameters"][k][0] == v


def _same_infos(a, b, path=""):
    assert list(a) == list(b), path  # the same keys in the same order
    for k in a:
        if isinstance(a[k], dict):
            _same_infos(a[k], b[k], f"{path}/{k}")
            continue
        assert type(a[k]) is type(b[k]) and a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, f"{path}/{k}"
        if a[k].dtype == object:
            for u, v in zip(a[k], b[k]):
                assert (u is None and v is None) or np.array_equal(u, v), f"{path}/{k}"
        else:
            assert np.array_equal(a[k], b[k]), f"{path}/{k}"


def test_add_infos_is_gymnasiums_add_info_env_by_env():
    """vector_env.add_infos against Gymnasium's VectorEnv._add_info called for each env in turn:
    nested dicts, keys some envs lack, Python and numpy scalars, arrays, objects, final_obs,
    and infos that already hold some of the keys."""
    for n, idx in ((7, [5, 1, 2, 6]), (50, list(range(49, 9, -1)))):  # (few envs: item by item; many: numpy's)
        for ragged in (True, False):  # (some keys missing in some envs; every env with every key)
            _check_add_infos(n, idx, ragged)


def _check_add_infos(n, idx, ragged):
    ref_env = SMAGripVectorEnv(num_envs=n)
    rng = np.random.default_rng(0)
    env_infos = []
    for k, i in enumerate(idx):
        d = {"final_obs": rng.random(3).astype(np.float32),
             "final_info": {"cost": np.float64(rng.random()), "phase": np.int64(k), "steps": int(k + 1),
                            "ok": bool(k % 2), **({"cycle": {"t": float(k)}} if k != 1 or not ragged else {})},
             "tag": f"env{i}", "vec": rng.random(2)}
        if k >= 2 or not ragged:
            d["late"] = 1.5 * k
        env_infos.append(d)
    start = {"cost": np.arange(n, dtype=float), "_cost": np.ones(n, bool), "final_info": {}}
    for pre in ({}, start):
        expected = {k: (dict(v) if isinstance(v, dict) else v.copy()) for k, v in pre.items()}
        for i, d in zip(idx, env_infos):
            expected = ref_env._add_info(expected, d, i)
        got = add_infos({k: (dict(v) if isinstance(v, dict) else v.copy()) for k, v in pre.items()}, env_infos, idx, n)
        _same_infos(got, expected)
    assert add_infos({}, [], [], n) == {}


def test_vector_env_metadata_and_spaces():
    venv = SMAGripVectorEnv(num_envs=2, dt_s=0.04, scene="fast")
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert venv.metadata["render_fps"] == 25
    assert venv.single_action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert venv.action_space.shape == (2, 1) and venv.observation_space.shape == (2, 13)
    assert venv.single_observation_space.dtype == np.float32
    assert np.all(np.isfinite(venv.single_observation_space.low))
    assert np.all(np.isfinite(venv.single_observation_space.high))


def test_vector_cycle_info_matches_single_envs():
    """A grip-release cycle under feedback control: info["cycle"] and termination by n_cycles."""
    kw = dict(preset="thesis", scene="fast", n_cycles=1, t_hold_s=0.2, max_episode_s=20.0)
    n = 2
    venv = SMAGripVectorEnv(num_envs=n, **kw)
    envs = [SMAGripEnv(**kw) for _ in range(n)]
    vobs, _ = venv.reset(seed=0)
    for i, e in enumerate(envs):
        e.reset(seed=i)
    ended = np.zeros(n, bool)
    for step in range(2000):
        closing = (vobs[:, 6] > 0.5) & (vobs[:, 8] < 0.5)
        a = np.where(closing, 1.0, -1.0).astype(np.float32)[:, None]
        a[1] = a[1] * 0.8  # a slower second finger: cycles end on different steps
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(a)
        for i, e in enumerate(envs):
            obs, rew, term, trunc, info = e.step(a[i])
            assert vterm[i] == term and vtrunc[i] == trunc
            assert ("cycle" in info) == bool(vinfo.get("_cycle", np.zeros(n, bool))[i])
            if "cycle" in info:
                for k, v in info["cycle"].items():
                    assert _close(vinfo["cycle"][k][i], v), k
            assert not trunc
            if term:
                assert vinfo["final_info"]["episode_metrics"]["cycles_completed"][i] == 1
                assert _close(vinfo["final_obs"][i], obs)
                obs, _ = e.reset()
                ended[i] = True
            assert _close(vobs[i], obs), (step, i)
        if ended.all():
            break
    assert ended.all()


def test_vector_reset_options_and_seed_lists():
    kw = dict(preset="default", scene="fast")
    n = 3
    venv = SMAGripVectorEnv(num_envs=n, **kw)
    single = SMAGripEnv(**kw)
    obs, _ = venv.reset(seed=5, options={"initial_temperature_C": 80})
    assert np.allclose(obs[:, 0], 80.0, atol=1e-4)
    for i in range(n):
        o, _ = single.reset(seed=5 + i, options={"initial_temperature_C": 80})
        assert _close(obs[i], o)
    obs, info = venv.reset(seed=5, options={"randomize": True})
    for i in range(n):
        o, inf = single.reset(seed=5 + i, options={"randomize": True})
        assert _close(obs[i], o)
        for k, v in inf["sampled_parameters"].items():
            assert info["sampled_parameters"][k][i] == v
    obs, info = venv.reset(seed=[7, None, 9], options={"randomize": False})
    o7, _ = single.reset(seed=7)
    assert _close(obs[0], o7) and "sampled_parameters" not in info
    with pytest.raises(ValueError, match="seeds"):
        venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="unknown reset option"):
        venv.reset(seed=0, options={"bogus": 1})


def test_vector_bad_inputs():
    with pytest.raises(RuntimeError, match="reset"):
        SMAGripVectorEnv(num_envs=2, scene="fast").step(np.zeros((2, 1)))
    venv = SMAGripVectorEnv(num_envs=2, scene="fast")
    venv.reset(seed=0)
    for bad in (np.nan, np.inf):
        with pytest.raises(ValueError, match="finite"):
            venv.step(np.array([[0.0], [bad]], dtype=np.float32))
    for num_envs in (0, -1, 1.5):
        with pytest.raises(ValueError, match="num_envs"):
            SMAGripVectorEnv(num_envs=num_envs)
    for kwargs, match in (({"foo": 1}, "unknown env argument"), ({"dt_s": 0.0}, "dt_s"), ({"n_cycles": 0}, "n_cycles"),
                          ({"open_fraction": 0.95}, "thresholds"), ({"scene": "x"}, "unknown scene"),
                          ({"preset": "x"}, "unknown preset")):
        with pytest.raises(ValueError, match=match):
            SMAGripVectorEnv(num_envs=2, **kwargs)


@pytest.mark.parametrize("preset, scene", [("thesis", "fast"), ("default", "full"), ("default", "quasistatic")])
def test_parallel_step_equals_serial_step(preset, scene):
    """The threaded step (prange over envs) gives exactly the serial step's results — every
    state and book byte, observation, reward, flag and info — across randomized parameters
    and autoresets; bad actions are rejected the same way, nothing advanced."""
    kw = _kwargs(preset, True, scene=scene)
    runs = {}
    for parallel in (False, True):
        venv = SMAGripVectorEnv(num_envs=7, parallel=parallel, **kw)
        assert venv.parallel is parallel
        obs, _ = venv.reset(seed=5)
        rng = np.random.default_rng(5)
        out = [obs.tobytes()]
        n_done = n_cycles = 0
        for _ in range(150):
            obs, rew, term, trunc, info = venv.step(_actions(rng, 7))
            out += [obs.tobytes(), rew.tobytes(), term.tobytes(), trunc.tobytes(), venv._buf.X.tobytes(),
                    venv._buf.XI.tobytes(), repr(sorted((k, repr(v)) for k, v in info.items()))]
            n_done += int(np.sum(term | trunc))
            n_cycles += int(np.sum(info.get("_cycle", 0)))
        runs[parallel] = out
        assert n_done >= 7  # the run crosses autoresets
        before = venv._buf.X.copy()
        bad = np.zeros((7, 1), dtype=np.float32)
        bad[4] = np.nan
        with pytest.raises(ValueError, match="finite"):
            venv.step(bad)
        from sma_grip_env.envs import kernel as K

        for cols in (slice(0, K.X_ACTION), slice(K.X_OUT, None)):  # all but the action just written
            assert np.array_equal(venv._buf.X[:, cols], before[:, cols], equal_nan=True)
    assert runs[False] == runs[True]


def test_failed_solve_is_a_non_finite_state_serial_and_threaded():
    """A sub-env whose quasi-static equilibrium solve fails (a NaN state) raises the env's
    non-finite error, serial and threaded alike, whichever thread steps it (an exception on
    a worker thread of the threaded step would be lost, so the kernels never raise)."""
    from sma_grip_env.envs import kernel as K

    for parallel in (False, True):
        for k in range(4):
            venv = SMAGripVectorEnv(num_envs=4, scene="quasistatic", parallel=parallel)
            venv.reset(seed=0)
            venv._buf.X[k, K.X_Q] = np.nan
            with pytest.raises(FloatingPointError, match="non-finite"):
                venv.step(np.zeros((4, 1), dtype=np.float32))


def test_parallel_validation():
    assert SMAGripVectorEnv(num_envs=2, scene="fast").parallel is False  # opt-in
    for bad in ("yes", 1, None):
        with pytest.raises(ValueError, match="parallel"):
            SMAGripVectorEnv(num_envs=2, parallel=bad)


def test_vector_env_pickles():
    venv = SMAGripVectorEnv(num_envs=2, scene="fast", randomization=True, max_episode_s=0.2)
    venv.reset(seed=3)
    venv.step(np.ones((2, 1), dtype=np.float32))
    clone = pickle.loads(pickle.dumps(venv))
    rng = np.random.default_rng(0)
    for _ in range(25):  # crosses two autoresets
        a = rng.uniform(-1, 1, (2, 1)).astype(np.float32)
        x, y = venv.step(a), clone.step(a)
        for u, v in zip(x[:4], y[:4]):
            assert np.array_equal(u, v)


def test_vector_rgb_render():
    venv = SMAGripVectorEnv(num_envs=2, scene="fast", render_mode="rgb_array")
    venv.reset(seed=0)
    frame = venv.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    venv.close()


# ---------------------------------------------------------------- gymnasium vector constructors
@pytest.mark.parametrize("env_id, preset", [("sma_grip_env:SMAGrip-v0", "default"),
                                            ("sma_grip_env:SMAGripThesis-v0", "thesis")])
def test_make_vec_vector_entry_point(env_id, preset):
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", scene="fast")
    assert isinstance(venv.unwrapped, SMAGripVectorEnv)
    assert venv.unwrapped.config.preset == preset
    obs, _ = venv.reset(seed=1)
    assert obs.shape == (2, 13)
    obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
    assert venv.observation_space.contains(obs) and rew.shape == (2,)
    venv.close()


def test_make_vec_sync_matches_native():
    sync = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=2, vectorization_mode="sync", scene="fast")
    native = SMAGripVectorEnv(num_envs=2, scene="fast")
    o1, _ = sync.reset(seed=2)
    o2, _ = native.reset(seed=2)
    assert _close(o1, o2)
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = rng.uniform(-1, 1, (2, 1)).astype(np.float32)
        o1, r1, *_ = sync.step(a)
        o2, r2, *_ = native.step(a)
        assert _close(o1, o2) and _close(r1, r2)
    sync.close()


@pytest.mark.slow
def test_async_vector_env_spawn():
    kw = dict(scene="fast", max_episode_s=0.2)
    fns = [functools.partial(make_registered_env, "sma_grip_env:SMAGrip-v0", **kw)] * 2
    pickle.dumps(fns[0])  # the factory pickles by reference
    venv = gym.vector.AsyncVectorEnv(fns, context="spawn")
    try:
        singles = [make_registered_env("sma_grip_env:SMAGrip-v0", **kw) for _ in range(2)]
        obs, _ = venv.reset(seed=3)
        for i, e in enumerate(singles):
            assert np.array_equal(obs[i], e.reset(seed=3 + i)[0])
        rng = np.random.default_rng(0)
        for k in range(10):  # one whole 10-step episode
            a = rng.uniform(-1, 1, (2, 1)).astype(np.float32)
            obs, rew, term, trunc, info = venv.step(a)
            for i, e in enumerate(singles):
                o, r, te, tr, _ = e.step(a[i])
                assert np.array_equal(obs[i], o) and rew[i] == r and term[i] == te and trunc[i] == tr
        assert trunc.all()
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 1), dtype=np.float32))  # NEXT_STEP autoreset
        assert venv.observation_space.contains(obs)
    finally:
        venv.close()


# ---------------------------------------------------------------- SB3 adapter
def test_sb3_vecenv_contract():
    from sma_grip_env.envs.sb3 import SB3VecEnv

    venv = SB3VecEnv(num_envs=2, scene="fast", max_episode_s=0.2)
    venv.seed(4)
    obs = venv.reset()
    assert obs.shape == (2, 13)
    native = SMAGripVectorEnv(num_envs=2, scene="fast", max_episode_s=0.2)
    assert np.array_equal(obs, native.reset(seed=4)[0])
    total = np.zeros(2)
    for k in range(10):
        obs, rew, dones, infos = venv.step(np.zeros((2, 1), dtype=np.float32))
        total += rew
        assert rew.dtype == np.float32 and dones.dtype == bool and len(infos) == 2
    assert dones.all()
    for i in range(2):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"].shape == (13,)
        assert infos[i]["episode"]["l"] == 10
        assert infos[i]["episode"]["r"] == pytest.approx(total[i], rel=1e-5)
        assert infos[i]["episode_metrics"]["episode_steps"] == 10
    venv.close()


def _ppo(env):
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu", verbose=0)
    model.learn(256)
    return model


@pytest.mark.parametrize("normalize", [False, True], ids=["plain", "vecnormalize"])
def test_ppo_on_sb3_vecenv(normalize):
    from stable_baselines3.common.vec_env import VecNormalize

    from sma_grip_env.envs.sb3 import SB3VecEnv

    env = SB3VecEnv(num_envs=4, scene="fast", max_episode_s=0.5)  # 25-step episodes
    if normalize:
        env = VecNormalize(env)
    model = _ppo(env)
    assert len(model.ep_info_buffer) >= 4
    assert all(ep["l"] == 25 and np.isfinite(ep["r"]) for ep in model.ep_info_buffer)
    if normalize:
        assert np.all(np.isfinite(env.obs_rms.mean)) and env.obs_rms.count > 256


def test_presets_accessor_gives_each_sub_env_its_randomized_parameters():
    from sma_grip_env.controllers.base import EnvHandle

    venv = SMAGripVectorEnv(num_envs=3, randomization=True, n_cycles=1, max_episode_s=2.0)
    _, infos = venv.reset(seed=4)
    pres = venv.presets
    assert len(pres) == 3 and all(p is not venv.base_task.preset for p in pres)
    assert len({p.params.thermal.T_amb_K for p in pres}) == 3
    for i, p in enumerate(pres):
        assert p.params.thermal.T_amb_K == pytest.approx(
            venv.base_task.preset.params.thermal.T_amb_K + infos["sampled_parameters"]["T_amb_offset_K"][i])
    handle = EnvHandle(venv)
    assert [handle.task_for(i).preset for i in range(3)] == list(pres)
    venv.reset(seed=4, options={"randomize": False})
    assert all(p is venv.base_task.preset for p in venv.presets)
