"""Evaluate controllers on the grip-cycle task: episodes, per-cycle metrics, a summary
per controller, the comparison table, JSON, and trace plots (``sma-grip evaluate``).

Episodes run in the native vector env (:class:`~sma_grip_env.envs.vector_env.SMAGripVectorEnv`),
up to ``batch`` at a time. Episode ``j`` is sub-env ``j`` of a vector env reset with seed
``seed``, i.e. identical to ``SMAGripEnv`` reset with seed ``seed + j`` — so every
controller sees the same episodes (the same randomized parameters, with ``--randomize``).
Each sub-env runs exactly one episode: after it ends, the sub-env's autoreset episodes are
ignored, and the controller sees them as released (no grip command), so it does no work
for them.

Summary schema (one dict per controller; the JSON maps controller name -> this dict):

============================  ==============================================================
``cycle_time_s_mean``/``_std`` cycle time (grip command -> open), over all completed cycles
``close_latency_s_mean``      grip command -> closed threshold
``open_latency_s_mean``       release command -> open threshold
``peak_temperature_C_max``    highest wire temperature of any step of any episode
``time_above_T_max_s_mean``   time above T_max per episode (``episode_cost * dt``)
``overheat_episodes``         episodes with any step above T_max
``energy_J_per_cycle_mean``   electrical energy ∫ i² R dt per completed cycle
``grip_force_N_mean``         mean tendon force while holding, per completed cycle
``success_rate``              fraction of episodes that completed all cycles, held the finger
                              above the hold threshold through every hold, and never exceeded
                              T_max (nor the damage temperature)
``episodes``, ``cycles``      episodes run, cycles completed (in total)
============================  ==============================================================

plus context: ``controller`` (class and settings), ``preset``, ``randomize``, ``seed``,
``n_cycles``, ``incomplete_episodes`` (fewer than n_cycles cycles: truncated or damaged),
``held_fraction_min``, ``action_repeat`` (only when not 1), and, for the optimal controller, ``cycle_time_bound_s_mean`` (the
planned lower bound). Means over no data are ``None`` in JSON (NaN in Python); the std is
the population std (ddof = 0).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .envs import task as tk
from .envs.observation import OBS_NAMES
from .envs.vector_env import SMAGripVectorEnv
from .params import KELVIN_OFFSET

SUMMARY_KEYS = ("cycle_time_s_mean", "cycle_time_s_std", "close_latency_s_mean", "open_latency_s_mean",
                "peak_temperature_C_max", "time_above_T_max_s_mean", "overheat_episodes",
                "energy_J_per_cycle_mean", "grip_force_N_mean", "success_rate", "episodes", "cycles")
TRACE_COLUMNS = ("time_s", "current_A", "temperature_C", "austenite_fraction", "tendon_force_N",
                 "theta1_deg", "theta2_deg", "theta3_deg", "grip_command", "holding")
DEFAULT_BATCH = 64
_GRIP = OBS_NAMES.index("grip_command")
_HOLDING = OBS_NAMES.index("holding")


@dataclass
class EpisodeResult:
    seed: int
    cycles: list[dict[str, float]] = field(default_factory=list)
    peak_temperature_C: float = -math.inf
    episode_cost: float = 0.0
    steps: int = 0
    terminated: bool = False
    truncated: bool = False
    plan_bounds_s: list[float] = field(default_factory=list)   # planned cycle times (optimal controller; inf: infeasible)


@dataclass
class EvalRun:
    """Everything one controller's evaluation produced."""

    name: str
    controller: Any
    episodes: list[EpisodeResult]
    task: tk.Task
    env_kwargs: dict[str, Any]
    seed: int
    trace: dict[str, np.ndarray] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def env_kwargs_for(preset: str = "default", randomize: bool = False, n_cycles: int | None = None,
                   **more: Any) -> dict[str, Any]:
    kw: dict[str, Any] = {"preset": preset, "randomization": bool(randomize)}
    if n_cycles is not None:
        kw["n_cycles"] = int(n_cycles)
    kw.update(more)
    return kw


def _obs_row(o: np.ndarray) -> dict[str, float]:
    return {n: float(v) for n, v in zip(OBS_NAMES, o)}


def run_episodes(controller, *, episodes: int, seed: int = 0, env_kwargs: dict[str, Any] | None = None,
                 batch: int | None = DEFAULT_BATCH, record_trace: bool = True, progress: Any = None,
                 name: str | None = None, seeds: Sequence[int] | None = None) -> EvalRun:
    """Run ``episodes`` episodes of ``controller`` (see the module docstring).

    ``seeds`` (one per episode) overrides ``seed + j``; ``batch`` None runs every episode
    in one vector env (needed for controllers with per-env parameter arrays)."""
    if not (isinstance(episodes, (int, np.integer)) and not isinstance(episodes, bool) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    seeds = [seed + j for j in range(episodes)] if seeds is None else [int(v) for v in seeds]
    if len(seeds) != episodes:
        raise ValueError(f"need {episodes} seeds, got {len(seeds)}")
    env_kwargs = dict(env_kwargs or {})
    name = name or getattr(controller, "name", type(controller).__name__)
    batch = episodes if batch is None else int(batch)
    results: list[EpisodeResult] = []
    kept_plans: list[list[Any]] = [[] for _ in range(episodes)]   # per episode, in cycle order
    trace = None
    base_task = None
    for start in range(0, episodes, batch):
        n = min(batch, episodes - start)
        venv = SMAGripVectorEnv(num_envs=n, **env_kwargs)
        base_task = venv.base_task
        dt = venv.config.decision_s   # simulated time per env step (action_repeat * dt_s)
        max_steps = int(math.ceil(venv.config.max_episode_s / dt)) + 1
        controller.reset(venv)
        obs, _ = venv.reset(seed=seeds[start:start + n])
        cycles: list[list[dict[str, float]]] = [[] for _ in range(n)]
        peak = np.full(n, -math.inf)
        cost = np.zeros(n)
        steps = np.zeros(n, dtype=np.int64)
        term_f = np.zeros(n, dtype=bool)
        trunc_f = np.zeros(n, dtype=bool)
        done = np.zeros(n, dtype=bool)
        want_trace = record_trace and start == 0
        rows = [(0.0, 0.0, obs[0].copy())] if want_trace else None
        for k in range(max_steps):
            n_log = controller.n_plans()
            o = obs
            if done.any():   # finished sub-envs run on (autoreset) unused: show them "released"
                o = obs.copy()
                o[done, _GRIP] = 0.0
                o[done, _HOLDING] = 0.0
            action = controller.act(o)
            for i, plan in controller.plans_since(n_log):
                if not done[i]:       # plans for autoreset episodes after the evaluated one do not count
                    kept_plans[start + i].append(plan)
            obs, _, term, trunc, info = venv.step(action)
            live = ~done
            peak = np.where(live, np.maximum(peak, info["temperature_C"]), peak)
            cost += np.where(live, info["cost"], 0.0)
            steps += live
            if "cycle" in info:
                for i in np.nonzero(info["_cycle"] & live)[0]:
                    cycles[i].append({kk: float(v[i]) for kk, v in info["cycle"].items() if not kk.startswith("_")})
            ended = (term | trunc) & live
            if want_trace and not done[0]:
                o0 = info["final_obs"][0] if ended[0] else obs[0]
                rows.append(((k + 1) * dt, float(info["current_A"][0]), np.asarray(o0).copy()))
            term_f |= term & live
            trunc_f |= trunc & live
            if progress is not None and ended.any():
                progress.update(int(ended.sum()))
            done |= ended
            if done.all():
                break
        venv.close()
        results.extend(EpisodeResult(seed=seeds[start + i], cycles=cycles[i], peak_temperature_C=float(peak[i]),
                                     episode_cost=float(cost[i]), steps=int(steps[i]), terminated=bool(term_f[i]),
                                     truncated=bool(trunc_f[i]),
                                     plan_bounds_s=[float(p.cycle_time_s) for p in kept_plans[start + i]])
                       for i in range(n))
        if want_trace:
            trace = _trace_arrays(rows)
    run = EvalRun(name=name, controller=controller, episodes=results, task=base_task, env_kwargs=env_kwargs,
                  seed=seeds[0], trace=trace)
    if any(kept_plans):
        run.extra.update(plan_extra(results))
        run.extra["plans"] = [p for ep in kept_plans for p in ep]
    return run


def plan_extra(episodes: Sequence[EpisodeResult]) -> dict[str, float]:
    """``cycle_time_bound_s_mean``: the mean planned bound over the feasible plans, in
    episode order (so that any split of the episodes into batches or tasks gives the
    same number to the last bit); empty when no episode was planned."""
    bounds = [b for ep in episodes for b in ep.plan_bounds_s]
    if not bounds:
        return {}
    finite = [b for b in bounds if math.isfinite(b)]
    return {"cycle_time_bound_s_mean": float(np.mean(finite)) if finite else math.nan}


def _trace_arrays(rows) -> dict[str, np.ndarray]:
    t = np.array([r[0] for r in rows])
    # current_A[k] is applied from t[k] to t[k+1]: shift by one (the last row repeats)
    cur = np.array([r[1] for r in rows[1:]] + [0.0])
    o = np.stack([r[2] for r in rows]).astype(float)
    ix = {n: i for i, n in enumerate(OBS_NAMES)}
    return {"time_s": t, "current_A": cur, "temperature_C": o[:, ix["temperature_C"]],
            "austenite_fraction": o[:, ix["austenite_fraction"]], "tendon_force_N": o[:, ix["tendon_force_N"]],
            "theta1_deg": np.degrees(o[:, ix["theta1_rad"]]), "theta2_deg": np.degrees(o[:, ix["theta2_rad"]]),
            "theta3_deg": np.degrees(o[:, ix["theta3_rad"]]), "grip_command": o[:, ix["grip_command"]],
            "holding": o[:, ix["holding"]]}


# --------------------------------------------------------------------------- summary
def _mean(x: Sequence[float]) -> float:
    x = [v for v in x if not math.isnan(v)]
    return float(np.mean(x)) if x else math.nan


def episode_success(ep: EpisodeResult, n_cycles: int) -> bool:
    return (len(ep.cycles) >= n_cycles and ep.episode_cost == 0
            and all(c["held_fraction"] >= 1.0 - 1e-9 for c in ep.cycles))


def summarize_episodes(episodes: Sequence[EpisodeResult], task: tk.Task) -> dict[str, Any]:
    """The schema's metrics (:data:`SUMMARY_KEYS` and a few more) over some episodes."""
    cfg = task.config
    n_cycles, dt = cfg.n_cycles, cfg.dt_s
    cyc = [c for ep in episodes for c in ep.cycles]
    col = lambda key: [c[key] for c in cyc]  # noqa: E731
    ct = col("cycle_time_s")
    return {
        "cycle_time_s_mean": _mean(ct),
        "cycle_time_s_std": float(np.std(ct)) if ct else math.nan,
        "close_latency_s_mean": _mean(col("close_latency_s")),
        "open_latency_s_mean": _mean(col("open_latency_s")),
        "peak_temperature_C_max": float(max(ep.peak_temperature_C for ep in episodes)),
        "time_above_T_max_s_mean": float(np.mean([ep.episode_cost * dt for ep in episodes])),
        "overheat_episodes": int(sum(ep.episode_cost > 0 for ep in episodes)),
        "energy_J_per_cycle_mean": _mean(col("energy_J")),
        "grip_force_N_mean": _mean(col("grip_force_N")),
        "success_rate": float(np.mean([episode_success(ep, n_cycles) for ep in episodes])),
        "episodes": len(episodes),
        "cycles": len(cyc),
        "incomplete_episodes": int(sum(len(ep.cycles) < n_cycles for ep in episodes)),
        "held_fraction_min": float(min(col("held_fraction"))) if cyc else math.nan,
    }


def summarize(run: EvalRun) -> dict[str, Any]:
    """The per-controller summary (schema in the module docstring)."""
    out = summarize_episodes(run.episodes, run.task)
    out.update({
        "controller": run.controller.describe() if hasattr(run.controller, "describe") else str(run.controller),
        "preset": str(run.env_kwargs.get("preset", "default")),
        "randomize": bool(run.env_kwargs.get("randomization", False)),
        "seed": int(run.seed),
        "n_cycles": int(run.task.config.n_cycles),
        "T_max_C": float(run.task.T_max_K - KELVIN_OFFSET),
    })
    if run.task.config.action_repeat != 1:
        out["action_repeat"] = int(run.task.config.action_repeat)
    out.update({k: v for k, v in run.extra.items() if k != "plans"})
    return out


def _json_clean(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _json_clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return None if not math.isfinite(f) else f
    if isinstance(v, np.integer):
        return int(v)
    return v


def write_json(summaries: dict[str, dict[str, Any]], path: str | Path) -> None:
    Path(path).write_text(json.dumps(_json_clean(summaries), indent=2) + "\n")


def _pm(m: float, s: float) -> str:
    return "—" if math.isnan(m) else f"{m:.2f} ± {s:.2f}"


def _f(v: float, fmt: str = ".2f") -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def format_table(summaries: dict[str, dict[str, Any]], markdown: bool = False, reference: str = "optimal") -> str:
    """One row per controller; ``vs optimal`` is the mean cycle time's excess over the
    ``reference`` controller's (when it was evaluated)."""
    ref = summaries.get(reference, {}).get("cycle_time_s_mean", math.nan)
    head = ("controller", "cycle s", "close s", "open s", "peak °C", ">T_max s", "overheat eps", "energy J/cyc",
            "force N", "success", "vs optimal")
    rows = []
    for name, s in summaries.items():
        ct = s["cycle_time_s_mean"]
        gap = "—" if (math.isnan(ref) or math.isnan(ct)) else f"{100.0 * (ct / ref - 1.0):+.1f} %"
        rows.append((name, _pm(ct, s["cycle_time_s_std"]), _f(s["close_latency_s_mean"]), _f(s["open_latency_s_mean"]),
                     _f(s["peak_temperature_C_max"], ".1f"), _f(s["time_above_T_max_s_mean"]),
                     f"{s['overheat_episodes']}/{s['episodes']}", _f(s["energy_J_per_cycle_mean"], ".1f"),
                     _f(s["grip_force_N_mean"]), f"{100.0 * s['success_rate']:.0f} %", gap))
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" if i == 0 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths))] + [fmt.format(*r) for r in rows])


# --------------------------------------------------------------------------- traces
def write_trace_csv(trace: dict[str, np.ndarray], path: str | Path) -> None:
    cols = [trace[c] for c in TRACE_COLUMNS]
    with open(path, "w") as fh:
        fh.write(",".join(TRACE_COLUMNS) + "\n")
        for row in zip(*cols):
            fh.write(",".join(f"{v:.6g}" for v in row) + "\n")


PANELS = (("current_A", "current [A]"), ("temperature_C", "temperature [°C]"),
          ("austenite_fraction", "austenite fraction"), ("tendon_force_N", "tendon force [N]"),
          ("theta1_deg", "θ1 [deg]"), ("theta2_deg", "θ2 [deg]"), ("theta3_deg", "θ3 [deg]"))
FILES = {"current": ("current_A",), "temperature": ("temperature_C",), "austenite_fraction": ("austenite_fraction",),
         "tendon_force": ("tendon_force_N",), "joint_angles": ("theta1_deg", "theta2_deg", "theta3_deg")}


def plot_traces(runs: Iterable[EvalRun], out_dir: str | Path, title: str = "") -> list[Path]:
    """First-episode traces of every run, one line per controller: an overview
    ``traces.png`` and one figure per quantity. T_max and As/Af/Ms/Mf are marked."""
    from .plotting import agg_figure, mark_transformation_temperatures

    runs = [r for r in runs if r.trace is not None]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not runs:
        return []
    task = runs[0].task
    T_max_C = task.T_max_K - KELVIN_OFFSET
    ok = [r for r in runs if all(episode_success(ep, task.config.n_cycles) for ep in r.episodes[:1])]
    t_end = max(r.trace["time_s"][-1] for r in (ok or runs))

    def draw(keys, path, height):
        fig = agg_figure((10, height))
        axes = np.atleast_1d(fig.subplots(len(keys), 1, sharex=True))
        labels = dict(PANELS)
        for ax, key in zip(axes, keys):
            for r in runs:
                kw = {"drawstyle": "steps-post"} if key == "current_A" else {}
                ax.plot(r.trace["time_s"], r.trace[key], lw=1.2, label=r.name, **kw)
            if key == "temperature_C":
                ax.axhline(T_max_C, color="black", lw=1.8, label=f"T_max = {T_max_C:g} °C")
                mark_transformation_temperatures(ax, task.preset.params.kinetics)
            ax.set_ylabel(labels[key])
            ax.grid(True, alpha=0.3)
            ax.set_xlim(0, t_end * 1.02)
        axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
        if "temperature_C" in keys:
            axes[list(keys).index("temperature_C")].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0),
                                                           fontsize="small")
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(title or f"first episode per controller — preset {task.preset.name}")
        fig.savefig(path, dpi=100, format="png")

    written = []
    p = out / "traces.png"
    draw([k for k, _ in PANELS], p, 16)
    written.append(p)
    for fname, keys in FILES.items():
        p = out / f"{fname}.png"
        draw(keys, p, 3.2 * len(keys) + 1)
        written.append(p)
    return written
