"""Shared helpers of the env test files (tests/test_env.py, tests/test_vector_env.py).

Kept import-light on purpose: ``make_registered_env`` is pickled by reference into
``spawn`` workers of ``gymnasium.vector.AsyncVectorEnv``, which import this module.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ENV_IDS = ("sma_grip_env:SMAGrip-v0", "sma_grip_env:SMAGripThesis-v0")
PRESETS = ("default", "thesis")


def make_registered_env(env_id: str = "sma_grip_env:SMAGrip-v0", **kwargs):
    """Module-level factory (picklable by reference) for AsyncVectorEnv(context="spawn")."""
    import gymnasium as gym

    return gym.make(env_id, **kwargs)


def assert_same(a, b, path="info"):
    """Exact, recursive equality of rollout data (dicts, arrays, floats; NaN == NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), f"{path}: {type(b)} is not a dict"
        assert set(a) == set(b), f"{path}: keys differ: {sorted(a)} vs {sorted(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True), f"{path}: {a!r} != {b!r}"
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        pass
    else:
        assert type(a) is type(b) and a == b, f"{path}: {a!r} != {b!r}"


def run_python(code: str, *, drop_display: bool = False, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (the test venv's python) from the repo root."""
    env = dict(os.environ)
    env.pop("MPLBACKEND", None)
    if drop_display:
        for k in ("DISPLAY", "WAYLAND_DISPLAY"):
            env.pop(k, None)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return subprocess.run([sys.executable, "-c", code], cwd=str(REPO), env=env, capture_output=True,
                          text=True, timeout=timeout)


# The vector env's batched kernels (the lanes, serial and over threads, and the scalar env step
# over threads) and the planner's rollout, compiled by a second process beside the controller's
# warm-up below
_WARM_BATCHED = """
import numpy as np
import gymnasium as gym
from sma_grip_env import system as S
from sma_grip_env.controllers.optimal import rollout
from sma_grip_env.envs.vector_env import SMAGripVectorEnv
for n, parallel in ((64, False), (64, True), (2, True)):
    venv = SMAGripVectorEnv(num_envs=n, parallel=parallel)
    venv.reset(seed=0)
    venv.step(venv.action_space.sample())
# the optimal planner's compiled rollout (a 0.1 s horizon: compiled, nothing planned)
env = gym.make("sma_grip_env:SMAGrip-v0").unwrapped
env.reset(seed=0)
rollout(env.task, S.State(*(np.array(a[:1], dtype=float) for a in env.state)), [0.5], [np.nan], horizon_s=0.1)
"""


def pytest_configure(config):
    """Under pytest-xdist, the controller process compiles the shared numba kernels once (into
    the on-disk cache) before the workers start; otherwise every worker compiles the same
    kernels at the same time from a cold cache (a fresh clone: +3 min of wall time). The numba
    compile is mostly numba's own typing and lowering (Python, one core: the single env's first
    step took 176-217 s cold on a Zen 5 host, 185 s with LLVM at -O1), so once the task is built
    (which compiles the finger's equations) the vector env's batched kernels and the planner's
    rollout compile in a second process, on the other core. Measured on a fresh clone there
    (docs/benchmarks.md, "The cold compile"): before, the workers each compiled ~130-150 s of
    kernels after a 205 s warm-up, 90 s of it the lanes, 45 s each the stability bench's finger
    step for the array form of the finger model (now the tuple form, which the env compiles)."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    import gymnasium as gym

    # first the task (its stroke: the finger held austenitic, system._hold_xi_kernel, which
    # compiles the finger's equations), then the second process, which loads them from the cache
    gym.make("sma_grip_env:SMAGrip-v0")
    batched = subprocess.Popen([sys.executable, "-c", _WARM_BATCHED], cwd=str(REPO))
    try:
        _warm_up()
    finally:
        if batched.wait() != 0:
            raise RuntimeError("the warm-up of the vector env's batched kernels failed (see above)")


def _warm_up():
    import gymnasium as gym

    from sma_grip_env import evaluation as ev
    from sma_grip_env.controllers.registry import make_controller
    from sma_grip_env.envs.vector_env import SMAGripVectorEnv

    for kw in ({}, {"action_repeat": 5, "markov_observation": True, "release_interlock": True, "randomization": True}):
        env = gym.make("sma_grip_env:SMAGrip-v0", **kw)
        env.reset(seed=0)
        for _ in range(3):
            env.step(env.action_space.sample())
        venv = SMAGripVectorEnv(num_envs=2, **kw)
        venv.reset(seed=0)
        venv.step(venv.action_space.sample())
    ev.run_episodes(make_controller("thermostat"), episodes=1, seed=0,
                    env_kwargs=ev.env_kwargs_for("default", n_cycles=1, max_episode_s=2.0))
    # the array API's step (system.step: simulate, the CLI; the planner's rollout is the other
    # process's)
    from sma_grip_env import system as S

    env = gym.make("sma_grip_env:SMAGrip-v0").unwrapped
    env.reset(seed=0)
    S.step(S.State(*(np.array(a[:1], dtype=float) for a in env.state)), 1.0, env.task.config.dt_s, env.task.model)
