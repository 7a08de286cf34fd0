"""Env steps per second of SMAGrip beside Gymnasium's CartPole and Pendulum, in one run.

Ratios (ours / peer) are what the targets are stated in: the default scene's single env
>= 0.5x CartPole-v1, the vector env >= 0.2x vectorized CartPole at 1024 envs. Actions are
pre-sampled so that only ``step`` is timed; episodes that end are reset (not timed apart).
The vector env is timed with its serial step and, where the process may use more than one
CPU, with its threaded step (``threads=`` in the row name; vectorized CartPole is one
thread of numpy).
"""

from __future__ import annotations

import time
from pathlib import Path
from dataclasses import dataclass

import gymnasium as gym
import numba
import numpy as np

import sma_grip_env  # noqa: F401  (registers the envs)
from sma_grip_env.envs.vector_env import PARALLEL_MIN_ENVS, usable_cpus


@dataclass(frozen=True)
class SpeedRow:
    name: str
    num_envs: int
    env_steps_per_s: float
    peer: str
    peer_env_steps_per_s: float

    @property
    def ratio(self) -> float:
        return self.env_steps_per_s / self.peer_env_steps_per_s


def _single_rate(env: gym.Env, steps: int, repeats: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    for a in actions[: min(50, steps)]:  # warm-up (and numba compilation)
        if any(env.step(a)[2:4]):
            env.reset()
    rates = []
    for _ in range(repeats):
        env.reset(seed=seed)
        t0 = time.perf_counter()
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(steps / (time.perf_counter() - t0))
    return float(np.median(rates))


def _vector_rate(venv, steps: int, repeats: int, seed: int = 0) -> float:
    venv.reset(seed=seed)
    venv.action_space.seed(seed)
    actions = [venv.action_space.sample() for _ in range(steps)]
    venv.step(actions[0])
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            venv.step(a)
        rates.append(steps * venv.num_envs / (time.perf_counter() - t0))
    return float(np.median(rates))


def run(steps: int = 20000, vector_steps: int = 100, scenes=("full", "fast", "quasistatic"),
        vector_sizes=(64, 1024), repeats: int = 5) -> list[SpeedRow]:
    """Every rate is the median over ``repeats`` timed passes over the same pre-sampled actions."""
    rows: list[SpeedRow] = []
    cart = _single_rate(gym.make("CartPole-v1"), max(steps, 20000), repeats)
    pend = _single_rate(gym.make("Pendulum-v1"), max(steps, 20000), repeats)
    rows.append(SpeedRow("Pendulum-v1", 1, pend, "CartPole-v1", cart))
    for sc in scenes:
        rate = _single_rate(gym.make("sma_grip_env:SMAGrip-v0", scene=sc), steps, repeats)
        rows.append(SpeedRow(f"SMAGrip-v0 scene={sc}", 1, rate, "CartPole-v1", cart))
    for n in vector_sizes:
        cv = _vector_rate(gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"),
                          max(vector_steps, 1000), repeats)
        # the serial step, and the threaded one where this process may use more than one CPU
        modes = [False] + ([True] if n >= PARALLEL_MIN_ENVS and usable_cpus() > 1 else [])
        for parallel in modes:
            venv = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                parallel=parallel)
            threads = numba.get_num_threads() if parallel else 1
            rows.append(SpeedRow(f"SMAGrip-v0 vector scene=full threads={threads}", n,
                                 _vector_rate(venv, vector_steps, repeats), "CartPole-v1 vector", cv))
    return rows


def markdown(rows: list[SpeedRow]) -> str:
    out = ["| env | envs | env-steps/s | peer | peer env-steps/s | ratio |", "|---|---:|---:|---|---:|---:|"]
    out += [f"| {r.name} | {r.num_envs} | {r.env_steps_per_s:,.0f} | {r.peer} | {r.peer_env_steps_per_s:,.0f} | "
            f"{r.ratio:.4f} |" for r in rows]
    return "\n".join(out)


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="sma-grip bench speed", description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20000, help="timed single-env steps per env and pass")
    p.add_argument("--vector-steps", type=int, default=100, help="timed batched steps per vector env and pass")
    p.add_argument("--repeats", type=int, default=5, help="timed passes; each rate is their median")
    p.add_argument("--markdown", default=None, help="also write the table to this file")
    a = p.parse_args(argv)
    if a.steps < 1 or a.vector_steps < 1 or a.repeats < 1:
        raise ValueError("--steps, --vector-steps and --repeats must be >= 1")
    table = markdown(run(steps=a.steps, vector_steps=a.vector_steps, repeats=a.repeats))
    print(table)
    if a.markdown:
        Path(a.markdown).write_text(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
