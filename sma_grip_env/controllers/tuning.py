"""Parameter search behind the ``*-tuned`` controllers (``sma-grip evaluate --tune``).

For each baseline kind (``onoff``, ``pwm``, ``thermostat``) a coarse grid, then a finer
grid around the best coarse point. Every grid point runs on the evaluation episodes
(seeds ``seed .. seed + episodes - 1``); the whole grid runs as one vector env, the
controller taking one parameter value per sub-env. The winner is the setting with the
smallest mean cycle time among those with zero overheating (no step above T_max on any
episode) and 100 % success (every cycle completed, held closed through the hold); ties go
to the lower energy per cycle.

Without randomization the episodes are deterministic (the seed only drives the
randomization), so every seed gives the same episode: the search then runs one episode
per setting, which is the same result as running all of them.
"""

from __future__ import annotations

import itertools
import math
from typing import Any, Callable

import numpy as np

from .. import evaluation as ev
from .openloop import OnOffController, PWMController
from .thermostat import ThermostatController

TUNING_MAX_EPISODE_S = 90.0   # a setting that needs longer for its three cycles is not the fastest


def _grid(**axes) -> list[dict[str, float]]:
    names = list(axes)
    return [dict(zip(names, vals)) for vals in itertools.product(*(axes[n] for n in names))]


def _r(x: np.ndarray) -> list[float]:
    return [round(float(v), 6) for v in x]


# coarse grids, and the refinement around the best coarse point
def _onoff_coarse(task) -> list[dict[str, float]]:
    I_max = task.config.I_max_A
    return _grid(current_A=_r(np.linspace(0.3, 1.0, 8) * I_max), on_time_s=_r(np.arange(0.5, 12.0 + 1e-9, 0.1)))


def _onoff_fine(best, task) -> list[dict[str, float]]:
    I_max = task.config.I_max_A
    cur = np.clip(best["current_A"] + np.array([-0.05, 0.0, 0.05]) * I_max, 0.1, I_max)
    return _grid(current_A=_r(np.unique(cur)), on_time_s=_r(best["on_time_s"] + np.arange(-0.1, 0.1 + 1e-9, 0.01)))


def _pwm_coarse(task) -> list[dict[str, float]]:
    return _grid(frequency_Hz=[2.0, 5.0, 10.0, 25.0], duty_close=_r(np.arange(0.2, 1.0 + 1e-9, 0.1)),
                 duty_hold=_r(np.arange(0.0, 0.6 + 1e-9, 0.1)))


def _pwm_fine(best, task) -> list[dict[str, float]]:
    dc = np.clip(best["duty_close"] + np.arange(-0.05, 0.05 + 1e-9, 0.025), 0.0, 1.0)
    dh = np.clip(best["duty_hold"] + np.arange(-0.05, 0.05 + 1e-9, 0.025), 0.0, 1.0)
    return _grid(frequency_Hz=[best["frequency_Hz"]], duty_close=_r(np.unique(dc)), duty_hold=_r(np.unique(dh)))


def _thermostat_coarse(task) -> list[dict[str, float]]:
    return _grid(close_offset_K=_r(np.arange(-12.0, 8.0 + 1e-9, 1.0)), hold_offset_K=_r(np.arange(-20.0, 6.0 + 1e-9, 2.0)),
                 band_K=[0.5, 1.0, 2.0, 4.0])


def _thermostat_fine(best, task) -> list[dict[str, float]]:
    return _grid(close_offset_K=_r(best["close_offset_K"] + np.arange(-0.5, 0.5 + 1e-9, 0.25)),
                 hold_offset_K=_r(best["hold_offset_K"] + np.arange(-1.0, 1.0 + 1e-9, 0.5)),
                 band_K=_r(np.unique(np.clip(best["band_K"] * np.array([0.5, 1.0]), 0.25, None))))


KINDS: dict[str, tuple[Callable, Callable, Callable]] = {
    "onoff": (OnOffController, _onoff_coarse, _onoff_fine),
    "pwm": (PWMController, _pwm_coarse, _pwm_fine),
    "thermostat": (ThermostatController, _thermostat_coarse, _thermostat_fine),
}


def evaluate_grid(kind: str, points: list[dict[str, float]], *, episodes: int, seed: int,
                  env_kwargs: dict[str, Any], progress: Any = None) -> list[dict[str, Any]]:
    """Summary per grid point (the evaluation schema plus ``settings``)."""
    klass = KINDS[kind][0]
    randomized = bool(env_kwargs.get("randomization", False))
    n_ep = episodes if randomized else 1
    names = list(points[0])
    arrays = {n: np.repeat([p[n] for p in points], n_ep) for n in names}
    ctrl = klass(**arrays)
    seeds = [seed + e for _ in points for e in range(n_ep)]
    kw = dict(env_kwargs)
    kw["max_episode_s"] = min(float(kw.get("max_episode_s", 120.0)), TUNING_MAX_EPISODE_S)
    run = ev.run_episodes(ctrl, episodes=len(seeds), seeds=seeds, env_kwargs=kw, batch=None, record_trace=False,
                          progress=progress)
    out = []
    for j, p in enumerate(points):
        s = ev.summarize_episodes(run.episodes[j * n_ep:(j + 1) * n_ep], run.task)
        s["settings"] = dict(p)
        s["episodes"] = episodes
        out.append(s)
    return out


def pick_best(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    ok = [r for r in rows if r["overheat_episodes"] == 0 and r["success_rate"] == 1.0
          and not math.isnan(r["cycle_time_s_mean"])]
    if not ok:
        return None
    return min(ok, key=lambda r: (round(r["cycle_time_s_mean"], 9), r["energy_J_per_cycle_mean"]))


def tune(kind: str, *, episodes: int = 20, seed: int = 0, env_kwargs: dict[str, Any] | None = None,
         progress_factory: Callable[[int, str], Any] | None = None) -> dict[str, Any]:
    """Run the search for one kind; returns {"kind", "best" (row or None), "evaluated"}."""
    if kind not in KINDS:
        raise ValueError(f"unknown tuning kind {kind!r} (known: {', '.join(KINDS)})")
    env_kwargs = dict(env_kwargs or {})
    _, coarse, fine = KINDS[kind]
    from ..envs.task import TaskConfig, compile_task

    task = compile_task(TaskConfig.from_kwargs(**env_kwargs))
    rows: list[dict[str, Any]] = []
    best = None
    for stage, points in (("coarse", coarse(task)), ("fine", None)):
        if points is None:
            if best is None:
                break
            points = fine(best["settings"], task)
        n_ep = episodes if env_kwargs.get("randomization") else 1
        bar = progress_factory(len(points) * n_ep, f"tune {kind} ({stage})") if progress_factory else None
        try:
            rows += evaluate_grid(kind, points, episodes=episodes, seed=seed, env_kwargs=env_kwargs, progress=bar)
        finally:
            if bar is not None:
                bar.close()
        cand = pick_best(rows)
        if cand is not None:
            best = cand
    return {"kind": kind, "best": best, "evaluated": len(rows)}
