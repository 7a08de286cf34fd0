"""Env steps per second of SMAGrip beside Gymnasium's CartPole and Pendulum, in one run.

Ratios (ours / peer) are what the targets are stated in (issue 16): the default scene's single
env >= 1.0x CartPole-v1, the vector env at 1024 envs >= 0.1x vectorized CartPole on one core and
>= 0.2x with both. Actions are
pre-sampled so that only ``step`` is timed; episodes that end are reset (not timed apart).
A row of its own times a randomized ``reset()`` against a nominal one (resets per second).

Paired rounds: this machine's speed drifts by tens of percent between seconds (a shared
virtual machine), so every round times one pass of the peer and, right after it, one pass
of each env compared with it; a row's ratio is the median over rounds of the per-round
ratio (with its smallest and largest), its rates the medians of the passes.

The vector env is timed with its serial step and, from :data:`THREADED_MIN_ENVS` envs up
where the process may use more than one CPU, with its threaded step (``parallel=True``;
``threads=`` in the row name; vectorized CartPole is one thread of numpy).
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym

import numba
import numpy as np

import sma_grip_env  # noqa: F401  (registers the envs)

THREADED_MIN_ENVS = 256
"""The vector env's threaded step (``parallel=True``) is timed from this many envs up."""


def usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class SpeedRow:
    name: str
    num_envs: int
    env_steps_per_s: float       # median over rounds
    peer: str
    peer_env_steps_per_s: float  # median over rounds
    ratio: float                 # median over rounds of the per-round ratio
    ratio_min: float
    ratio_max: float


class _Single:
    """One single env with its pre-sampled actions; :meth:`rate` times one pass."""

    def __init__(self, env: gym.Env, steps: int, seed: int = 0) -> None:
        self.env, self.seed = env, seed
        env.reset(seed=seed)
        env.action_space.seed(seed)
        self.actions = [env.action_space.sample() for _ in range(steps)]
        for a in self.actions[: min(50, steps)]:  # warm-up (and numba compilation)
            if any(env.step(a)[2:4]):
                env.reset()

    def rate(self) -> float:
        env = self.env
        env.reset(seed=self.seed)
        t0 = time.perf_counter()
        for a in self.actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return len(self.actions) / (time.perf_counter() - t0)


class _Vector:
    """One vector env (autoresetting) with its pre-sampled batched actions."""

    def __init__(self, venv, steps: int, seed: int = 0) -> None:
        self.venv = venv
        venv.reset(seed=seed)
        venv.action_space.seed(seed)
        self.actions = [venv.action_space.sample() for _ in range(steps)]
        venv.step(self.actions[0])  # warm-up (and numba compilation)

    def rate(self) -> float:
        t0 = time.perf_counter()
        for a in self.actions:
            self.venv.step(a)
        return len(self.actions) * self.venv.num_envs / (time.perf_counter() - t0)


class _Resets:
    """One single env's ``reset()`` (nominal or randomized); :meth:`rate` times resets per second."""

    def __init__(self, env: gym.Env, resets: int, seed: int = 0) -> None:
        self.env, self.resets = env, resets
        env.reset(seed=seed)
        for _ in range(min(20, resets)):  # warm-up
            env.reset()

    def rate(self) -> float:
        t0 = time.perf_counter()
        for _ in range(self.resets):
            self.env.reset()
        return self.resets / (time.perf_counter() - t0)


def _paired(peer, peer_name: str, subjects: list[tuple[str, int, object]], rounds: int) -> list[SpeedRow]:
    """Rows for ``subjects`` (name, num_envs, timer) against ``peer``, timed in paired rounds."""
    peer_rates, rates = [], [[] for _ in subjects]
    for _ in range(rounds):
        peer_rates.append(peer.rate())
        for j, (_, _, timer) in enumerate(subjects):
            rates[j].append(timer.rate())
    peer_rates = np.array(peer_rates)
    rows = []
    for (name, n, _), r in zip(subjects, rates):
        r = np.array(r)
        ratios = r / peer_rates
        rows.append(SpeedRow(name, n, float(np.median(r)), peer_name, float(np.median(peer_rates)),
                             float(np.median(ratios)), float(ratios.min()), float(ratios.max())))
    return rows


FIRST_PASS_YAML = """base: default
force: {k_t_N_m: .inf}
finger: {contact_stiffness_Nm_per_rad: 0.0}
kinetics: {stress_shift_M_K_per_MPa: 0.0, stress_shift_A_K_per_MPa: 0.0}
"""


def run(steps: int = 20000, vector_steps: int = 100, scenes=("full", "fast", "quasistatic"),
        vector_sizes=(64, 1024), rounds: int = 9) -> list[SpeedRow]:
    cart = _Single(gym.make("CartPole-v1"), steps)
    singles = [("Pendulum-v1", 1, _Single(gym.make("Pendulum-v1"), steps))]
    singles += [(f"SMAGrip-v0 scene={sc}", 1, _Single(gym.make("sma_grip_env:SMAGrip-v0", scene=sc), steps))
                for sc in scenes]
    with tempfile.TemporaryDirectory() as tmp:
        # what the second-pass physics costs (docs/model.md §2.4, §2.10, §3.2): the same preset
        # with the rigid tendon, no contact stops and stress-free transformation temperatures
        plain = Path(tmp) / "default-first-pass.yaml"
        plain.write_text(FIRST_PASS_YAML)
        singles.append(("SMAGrip-v0 scene=full, no compliance/contact/stress shift", 1,
                        _Single(gym.make("sma_grip_env:SMAGrip-v0", preset=str(plain)), steps)))
    rows = _paired(cart, "CartPole-v1", singles, rounds)
    # a randomized reset beside a nominal one (rates here are resets/s; the nominal reset writes a
    # cached initial state, core.Params.nominal_initial — issue 13's "at most 2x" was stated
    # against a nominal reset that solved its equilibrium, docs/benchmarks.md)
    resets = max(1, steps // 100)
    rows += _paired(_Resets(gym.make("sma_grip_env:SMAGrip-v0"), resets), "SMAGrip-v0 nominal reset (resets/s)",
                    [("SMAGrip-v0 randomized reset (resets/s)", 1,
                      _Resets(gym.make("sma_grip_env:SMAGrip-v0", randomization=True), resets))], rounds)
    for n in vector_sizes:
        cv = _Vector(gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point"),
                     10 * vector_steps)  # ~1/10 of our pass: long enough to time
        # the serial step, and the threaded one where this process may use more than one CPU
        modes = [False] + ([True] if n >= THREADED_MIN_ENVS and usable_cpus() > 1 and numba.get_num_threads() > 1
                           else [])
        ours = []
        for parallel in modes:
            venv = gym.make_vec("sma_grip_env:SMAGrip-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                parallel=parallel)
            threads = numba.get_num_threads() if parallel else 1
            ours.append((f"SMAGrip-v0 vector scene=full threads={threads}", n, _Vector(venv, vector_steps)))
        rows += _paired(cv, "CartPole-v1 vector", ours, rounds)
    return rows


def markdown(rows: list[SpeedRow]) -> str:
    out = ["| env | envs | env-steps/s | peer | peer env-steps/s | ratio (median of rounds) | ratio min–max |",
           "|---|---:|---:|---|---:|---:|---:|"]
    out += [f"| {r.name} | {r.num_envs} | {r.env_steps_per_s:,.0f} | {r.peer} | {r.peer_env_steps_per_s:,.0f} | "
            f"{r.ratio:.4f} | {r.ratio_min:.4f}–{r.ratio_max:.4f} |" for r in rows]
    return "\n".join(out)


def main(argv=None) -> int:
    from ..cli import _Parser, positive_int
    from ..outputs import Outputs

    p = _Parser(prog="sma-grip bench speed", description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=positive_int, default=20000, help="timed single-env steps per env and pass")
    p.add_argument("--vector-steps", type=positive_int, default=100,
                   help="timed batched steps per vector env and pass")
    p.add_argument("--rounds", type=positive_int, default=9, help="paired rounds (peer pass, then each env's pass)")
    p.add_argument("--markdown", default=None, help="also write the table to this file")
    a = p.parse_args(argv)
    Outputs.check_file(a.markdown, "--markdown")  # before the timing runs
    table = markdown(run(steps=a.steps, vector_steps=a.vector_steps, rounds=a.rounds))
    print(table)
    if a.markdown:
        with Outputs() as o:
            o.write_text(a.markdown, table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
