"""Record reference trajectories of SMAGripEnv / SMAGripVectorEnv for tests/test_task_equivalence.py.

Run from the repository root: ``python scripts/record_env_reference.py`` writes
``tests/data/env_reference.npz``. It was run on the code before the task bookkeeping and
the observation moved into compiled code (commit 554f043; re-recorded at 22d116e, the numpy
bookkeeping with the calibrated default preset, its shaping potential patched to today's
(warmth 1 at As, clipped at 1)), so the test checks that the
compiled env reproduces those trajectories (observations, rewards, termination, infos).

Each scenario steps the env with recorded actions: a mix of uniform random actions,
extreme (out-of-box) actions, and a bang-bang grip policy that completes cycles, with
resets when an episode ends. Infos are flattened into ``key/sub_key`` arrays with a
presence mask (phase names become indices).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sma_grip_env.envs.grip_env import SMAGripEnv  # noqa: E402
from sma_grip_env.envs.task import PHASE_NAMES  # noqa: E402
from sma_grip_env.envs.vector_env import SMAGripVectorEnv  # noqa: E402

OUT = ROOT / "tests" / "data" / "env_reference.npz"

# the reward weights the data were recorded with (the defaults until issue 18 turned the shaping off)
# and the thermal potential of then (warmth 1 at As; Af since issue 13)
RECORDED_REWARD = dict(shaping=1.0, shaping_thermal=1.0, shaping_gamma=1.0, shaping_thermal_to="As")
# the default preset the data were recorded with (before the second fidelity pass refitted it):
# passed explicitly, like the reward weights
FIRST_PASS_DEFAULT = str(ROOT / "tests" / "data" / "default_first_pass.yaml")

# name -> (env kwargs, reset options, n_steps, seed)
SINGLE = {
    "default_full": (dict(preset=FIRST_PASS_DEFAULT, n_cycles=2, t_hold_s=0.3, max_episode_s=30.0, reward=RECORDED_REWARD), {}, 3000, 1),
    "default_full_rand": (dict(preset=FIRST_PASS_DEFAULT, n_cycles=2, t_hold_s=0.3, max_episode_s=30.0, randomization=True,
                                 reward=RECORDED_REWARD), {}, 3000, 2),
    "thesis_full": (dict(preset="thesis", n_cycles=2, t_hold_s=0.3, max_episode_s=5.0, reward=RECORDED_REWARD),
                    {}, 800, 3),
    "thesis_fast_rand": (dict(preset="thesis", scene="fast", n_cycles=1, t_hold_s=0.2, max_episode_s=4.0,
                              randomization=True, reward=RECORDED_REWARD), {}, 600, 4),
    "default_quasistatic": (dict(preset=FIRST_PASS_DEFAULT, scene="quasistatic", n_cycles=2, t_hold_s=0.3, max_episode_s=30.0,
                                 reward=RECORDED_REWARD), {}, 2000, 5),
    "default_damage": (dict(preset=FIRST_PASS_DEFAULT, T_max_C=102.0, T_damage_C=106.0, max_episode_s=3.0,
                            reward=dict(energy=0.3, shaping=0.5, shaping_thermal=2.0, shaping_gamma=1.0, shaping_thermal_to="As")), {}, 400, 6),
    "default_hot_start": (dict(preset=FIRST_PASS_DEFAULT, n_cycles=1, t_hold_s=0.2, max_episode_s=12.0, dt_s=0.03, reward=RECORDED_REWARD),
                          {"initial_temperature_C": 95.0}, 800, 7),
}
VECTOR = {
    "vector_default_rand": (dict(preset=FIRST_PASS_DEFAULT, n_cycles=1, t_hold_s=0.2, max_episode_s=2.4, T_max_C=102.0, T_damage_C=106.0,
                                 randomization=True, reward=RECORDED_REWARD), 4, 300, 8),
    "vector_thesis": (dict(preset="thesis", n_cycles=2, t_hold_s=0.2, max_episode_s=4.0, reward=RECORDED_REWARD),
                      3, 500, 9),
}


def policy(rng: np.random.Generator, phase: np.ndarray, T_C: np.ndarray, k: int) -> np.ndarray:
    """Per env: random in [-1.2, 1.2] for the first 100 steps; then, while gripping, 15% random,
    5% extreme (+-5, +-1) and else bang-bang toward ~115 degC; while releasing mostly no current
    (with a few -5 and small currents), so that cycles complete."""
    n = phase.shape[0]
    u = rng.uniform(size=n)
    rand = rng.uniform(-1.2, 1.2, size=n)
    if k < 100:
        return rand.astype(np.float32)
    grip = (phase == 0) | (phase == 1)
    extreme = rng.choice(np.array([-5.0, -1.0, 1.0, 5.0]), size=n)
    bang = np.where(T_C < 115.0 + 10.0 * np.sin(0.05 * k), 1.0, -1.0)
    a_grip = np.where(u < 0.15, rand, np.where(u < 0.2, extreme, bang))
    a_release = np.where(u < 0.05, -5.0, np.where(u < 0.1, rng.uniform(-1.0, -0.7, size=n), -1.0))
    return np.where(grip, a_grip, a_release).astype(np.float32)


def flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "/"))
        elif k == "phase":
            # a name when recorded; an index into PHASE_NAMES since issue 18
            idx = lambda x: np.nan if x is None else float(PHASE_NAMES.index(x) if isinstance(x, str) else x)  # noqa: E731
            out[key] = np.array([idx(x) for x in v]) if np.ndim(v) else idx(v)
            if np.ndim(v) and "_phase" in d:  # an int array (vector env): NaN where absent, as None was
                out[key] = np.where(d["_phase"], out[key], np.nan)
        elif isinstance(v, np.ndarray) and v.dtype == object:
            shape = next(np.shape(x) for x in v if x is not None)
            out[key] = np.stack([np.full(shape, np.nan) if x is None else np.asarray(x, dtype=float) for x in v])
        else:
            out[key] = np.asarray(v, dtype=float)
    return out


def pack(name: str, rows: list[dict[str, np.ndarray]], store: dict[str, np.ndarray]) -> None:
    """rows[k] = flattened dict of step k; stores name/key (NaN where absent) and name/key#mask."""
    keys = sorted(set().union(*rows))
    for key in keys:
        shape = next(np.shape(r[key]) for r in rows if key in r)
        arr = np.full((len(rows),) + shape, np.nan)
        mask = np.zeros(len(rows), dtype=bool)
        for i, r in enumerate(rows):
            if key in r:
                arr[i] = r[key]
                mask[i] = True
        store[f"{name}/{key}"] = arr
        store[f"{name}/{key}#mask"] = mask


def record_single(kw, options, n_steps, seed):
    env = SMAGripEnv(**kw)
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed, options=options)
    rows = [{"reset": 1.0, "obs": obs, **flatten(info)}]
    phase, T_C = np.zeros(1), np.array([20.0])
    for k in range(n_steps):
        a = policy(rng, phase, T_C, k)
        obs, r, te, tr, info = env.step(a)
        row = {"action": a, "obs": obs, "reward": r, "terminated": te, "truncated": tr, **flatten(info)}
        phase, T_C = np.array([row["phase"]]), np.array([info["temperature_C"]])
        rows.append(row)
        if te or tr:
            obs, info = env.reset(options=options)
            rows.append({"reset": 1.0, "obs": obs, **flatten(info)})
            phase, T_C = np.zeros(1), np.array([20.0])
    return rows


def record_vector(kw, n_envs, n_steps, seed):
    venv = SMAGripVectorEnv(num_envs=n_envs, **kw)
    rng = np.random.default_rng(seed)
    obs, info = venv.reset(seed=seed)
    rows = [{"reset": 1.0, "obs": obs, **flatten(info)}]
    phase, T_C = np.zeros(n_envs), np.full(n_envs, 20.0)
    for k in range(n_steps):
        a = policy(rng, phase, T_C, k)[:, None]
        obs, r, te, tr, info = venv.step(a)
        rows.append({"action": a, "obs": obs, "reward": r, "terminated": te, "truncated": tr, **flatten(info)})
        # the observation carries the phase (grip command, holding): closing/holding -> grip
        phase = np.where(obs[:, 6] > 0.5, 0.0, 2.0)
        T_C = info["temperature_C"]
    return rows


def main() -> int:
    store: dict[str, np.ndarray] = {}
    for name, (kw, options, n, seed) in SINGLE.items():
        pack(name, record_single(kw, options, n, seed), store)
    for name, (kw, n_envs, n, seed) in VECTOR.items():
        pack(name, record_vector(kw, n_envs, n, seed), store)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT, **store)
    print(f"wrote {OUT} ({len(store)} arrays)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
