"""The grip-cycle task (SPEC §5), batched: configuration, thresholds, bookkeeping, reward.

One implementation of the task logic serves the single env (batch of one) and the vector
env. Physics comes from :mod:`sma_grip_env.system`; this module adds only the command
schedule (grip / hold / release), thresholds, reward, cost and per-cycle metrics.

Phases of a cycle (``phase`` array):

* ``CLOSING`` (grip command on): ends when the tendon excursion reaches the closed
  threshold — close latency;
* ``HOLDING`` (grip command on): lasts ``t_hold_s``; ``held`` tracks whether the finger
  stays above the hold threshold;
* ``OPENING`` (release command): ends when the excursion falls below the open
  threshold — open latency. The next cycle's grip command follows at once.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .. import system as S
from ..params import KELVIN_OFFSET, ParameterError, Preset, load_preset, override

CLOSING, HOLDING, OPENING, DONE = 0, 1, 2, 3
PHASE_NAMES = ("closing", "holding", "opening", "done")


@dataclass(frozen=True)
class RewardWeights:
    """Per-second reward weights (the reward is a sum of rates times dt)."""

    time: float = 1.0          # -time per second of an unfinished episode
    overheat: float = 2.0      # -overheat per second per 10 K above T_max
    not_held: float = 2.0      # -not_held per second while holding but not closed
    energy: float = 0.0        # -energy per joule of Joule heat
    shaping: float = 1.0       # potential-based shaping on closure progress (0 = off)
    shaping_thermal: float = 1.0  # potential-based shaping on wire temperature toward Af (0 = off)
    damage: float = 10.0       # one-off penalty when the damage temperature ends the episode,
                               # on top of time * max_episode_s (so that ending early never pays)


@dataclass(frozen=True)
class Randomization:
    """Per-reset ranges (low, high) of the uncertain parameters; ``enabled`` False = off.

    Multipliers act on the preset's value; offsets are added (kelvin).
    """

    enabled: bool = False
    convection_scale: tuple[float, float] = (0.8, 1.2)
    resistance_scale: tuple[float, float] = (0.9, 1.1)
    T_amb_offset_K: tuple[float, float] = (-5.0, 10.0)
    transformation_offset_K: tuple[float, float] = (-3.0, 3.0)


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines an SMAGrip task instance (documented in the env docstring)."""

    preset: str = "default"
    scene: str = "full"
    dt_s: float = 0.02
    I_max_A: float = 2.5
    T_max_C: float | None = None          # default: Af + 30 K
    T_damage_C: float | None = None       # default: T_max + 100 K
    t_hold_s: float = 1.0
    n_cycles: int = 3
    closed_fraction: float = 0.9
    hold_fraction: float = 0.8
    open_fraction: float = 0.5
    stroke_reference_s: float = 5.0      # the stroke is what the austenitic wire pulls in this time
    max_episode_s: float = 120.0
    reward: RewardWeights = field(default_factory=RewardWeights)
    randomization: Randomization = field(default_factory=Randomization)

    def __post_init__(self) -> None:
        for name in ("dt_s", "I_max_A", "t_hold_s", "max_episode_s", "stroke_reference_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"{name}: must be finite and > 0, got {v!r}")
        if not (isinstance(self.n_cycles, int) and self.n_cycles >= 1):
            raise ParameterError(f"n_cycles: must be an integer >= 1, got {self.n_cycles!r}")
        if not (0 < self.open_fraction < self.hold_fraction <= self.closed_fraction < 1):
            raise ParameterError("thresholds: need 0 < open_fraction < hold_fraction <= closed_fraction < 1")
        S.get_scene(self.scene)

    @classmethod
    def from_kwargs(cls, **kw: Any) -> "TaskConfig":
        """Build from env keyword arguments; nested ``reward`` / ``randomization`` may be dicts."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(kw) - names
        if unknown:
            raise ParameterError(f"unknown env argument(s): {', '.join(sorted(unknown))}")
        if isinstance(kw.get("reward"), dict):
            kw["reward"] = _nested(RewardWeights, kw["reward"], "reward")
        if isinstance(kw.get("randomization"), dict):
            kw["randomization"] = _nested(Randomization, kw["randomization"], "randomization")
        if isinstance(kw.get("randomization"), bool):
            kw["randomization"] = Randomization(enabled=kw["randomization"])
        if isinstance(kw.get("preset"), Path):
            kw["preset"] = str(kw["preset"])
        return cls(**kw)


def _nested(klass, d, name):
    names = {f.name for f in dataclasses.fields(klass)}
    unknown = set(d) - names
    if unknown:
        raise ParameterError(f"unknown {name} key(s): {', '.join(sorted(unknown))}")
    d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    return klass(**d)


class Task(NamedTuple):
    """A compiled task: physics model plus thresholds derived from it (all SI)."""

    config: TaskConfig
    preset: Preset
    model: S.Model
    excursion_open_m: float     # equilibrium excursion with the wire cold (xi = 0)
    excursion_full_m: float     # excursion after holding the wire austenitic (xi = 1) for stroke_reference_s
    closed_m: float
    hold_m: float
    open_m: float
    T_max_K: float
    T_damage_K: float
    warm_from_K: float          # shaping: the wire is "cold" (0) at this temperature ...
    warm_to_K: float            # ... and "warm" (1) at this one (nominal T_amb and Af)


def compile_task(config: TaskConfig, preset: Preset | None = None, limits_from: "Task | None" = None) -> Task:
    """Build the physics model and the reachable thresholds for a config (and preset).

    The stroke runs from the cold equilibrium (xi = 0, where every episode starts) to the
    excursion the finger reaches when the wire is held austenitic (xi = 1) for
    ``stroke_reference_s`` from there. With elastic flexures that is the xi = 1 equilibrium
    (to < 1e-6 of the stroke after 5 s); the calibrated hysteretic flexures creep toward it
    only logarithmically (76 % after 5 s, 80 % after 30 s on ``default``), so a threshold on
    the equilibrium would be out of reach.

    ``limits_from``: keep that task's T_max and T_damage (a randomized wire is held to the
    nominal constraint, so the cost means the same in every episode).
    """
    pre = preset or load_preset(config.preset)
    model = S.build_model(pre.params, config.scene)
    ex0 = float(S.fg.tendon_excursion(S.equilibrium_theta(0.0, model), model.finger))
    ex1 = float(S.fg.tendon_excursion(S.theta_after_holding(1.0, config.stroke_reference_s, model), model.finger))
    if not ex1 > ex0 + 1e-3:
        raise ParameterError(f"preset {pre.name!r}: the austenitic wire does not close the finger "
                             f"(excursion {ex0 * 1e3:.2f} -> {ex1 * 1e3:.2f} mm)")
    stroke = ex1 - ex0
    kin = pre.params.kinetics
    T_max = kin.Af_K + 30.0 if config.T_max_C is None else config.T_max_C + KELVIN_OFFSET
    T_dmg = T_max + 100.0 if config.T_damage_C is None else config.T_damage_C + KELVIN_OFFSET
    warm = (pre.params.thermal.T_amb_K, kin.Af_K)
    if limits_from is not None:
        T_max, T_dmg = limits_from.T_max_K, limits_from.T_damage_K
        warm = (limits_from.warm_from_K, limits_from.warm_to_K)
    elif not T_dmg > T_max > kin.Af_K:
        raise ParameterError("temperatures: need T_damage_C > T_max_C > Af")
    return Task(config=config, preset=pre, model=model, excursion_open_m=ex0, excursion_full_m=ex1,
                closed_m=ex0 + config.closed_fraction * stroke, hold_m=ex0 + config.hold_fraction * stroke,
                open_m=ex0 + config.open_fraction * stroke, T_max_K=T_max, T_damage_K=T_dmg,
                warm_from_K=warm[0], warm_to_K=warm[1])


def sample_preset(base: Preset, rnd: Randomization, rng: np.random.Generator) -> tuple[Preset, dict[str, float]]:
    """Draw one randomized preset (validated like any preset) and the sampled values."""
    u = lambda lo_hi: float(rng.uniform(*lo_hi))  # noqa: E731
    s = {"convection_scale": u(rnd.convection_scale), "resistance_scale": u(rnd.resistance_scale),
         "T_amb_offset_K": u(rnd.T_amb_offset_K), "transformation_offset_K": u(rnd.transformation_offset_K)}
    th, kin = base.params.thermal, base.params.kinetics
    d = s["transformation_offset_K"]
    pre = override(base, {
        "thermal": {"convection_scale": th.convection_scale * s["convection_scale"],
                    "h_W_m2K": th.h_W_m2K * s["convection_scale"],
                    "R_ohm": th.R_ohm * s["resistance_scale"],
                    "resistivity_M_ohm_m": th.resistivity_M_ohm_m * s["resistance_scale"],
                    "resistivity_A_ohm_m": th.resistivity_A_ohm_m * s["resistance_scale"],
                    "T_amb_K": th.T_amb_K + s["T_amb_offset_K"]},
        "kinetics": {"As_K": kin.As_K + d, "Af_K": kin.Af_K + d, "Ms_K": kin.Ms_K + d, "Mf_K": kin.Mf_K + d},
    }, name=f"{base.name}+randomized")
    return pre, s


# ------------------------------------------------------------------ bookkeeping
class Book(NamedTuple):
    """Per-env task bookkeeping arrays (batch shape (B,))."""

    phase: np.ndarray          # int: CLOSING / HOLDING / OPENING / DONE
    t_phase: np.ndarray        # s since the phase began
    cycle: np.ndarray          # int: index of the current cycle
    t_cycle: np.ndarray        # s since the cycle's grip command
    close_latency: np.ndarray  # s (nan until closed)
    peak_T: np.ndarray         # K, this cycle
    t_above: np.ndarray        # s above T_max, this cycle
    energy: np.ndarray         # J, this cycle
    hold_force: np.ndarray     # N s integrated over the hold
    hold_time: np.ndarray      # s of hold integrated
    held_closed: np.ndarray    # s of hold spent above the hold threshold
    ep_cost: np.ndarray        # episode sum of info["cost"]
    ep_return: np.ndarray
    ep_steps: np.ndarray


def new_book(B: int, T_K) -> Book:
    z = np.zeros(B)
    return Book(phase=np.zeros(B, dtype=np.int64), t_phase=z.copy(), cycle=np.zeros(B, dtype=np.int64),
                t_cycle=z.copy(), close_latency=np.full(B, np.nan), peak_T=np.array(T_K, dtype=float).copy(),
                t_above=z.copy(), energy=z.copy(), hold_force=z.copy(), hold_time=z.copy(),
                held_closed=z.copy(), ep_cost=z.copy(), ep_return=z.copy(), ep_steps=np.zeros(B, dtype=np.int64))


def progress(excursion_m, task: Task):
    """Normalized closure: 0 at the cold equilibrium, 1 at the closed threshold."""
    return (excursion_m - task.excursion_open_m) / (task.closed_m - task.excursion_open_m)


def potential(phase, cycle, excursion_m, T_K, task: Task):
    """Shaping potential phi, increasing along a good cycle and never dropping at a phase change.

    With u = shaping * closure_progress + shaping_thermal * warmth (warmth 0 at the nominal
    ambient, 1 at the nominal Af) and C = 2 (shaping + shaping_thermal):
    gripping phi = C k + u; releasing phi = C k + C - u (k = completed cycles); done
    phi = C (n_cycles + 1). Heating and closing while gripping, cooling and opening while
    releasing and completing cycles all raise phi; as phi depends only on the env state,
    the shaping phi' - phi leaves the optimal policy unchanged (Ng et al. 1999).
    """
    w = task.config.reward
    p = np.clip(progress(excursion_m, task), -0.5, 1.5)
    warm = np.clip((T_K - task.warm_from_K) / (task.warm_to_K - task.warm_from_K), 0.0, 1.5)
    u = w.shaping * p + w.shaping_thermal * warm
    C = 2.0 * (w.shaping + w.shaping_thermal)
    base = C * cycle
    return np.where(phase == DONE, C * (task.config.n_cycles + 1),
                    np.where(phase == OPENING, base + C - u, base + u))


def grip_command(phase):
    return (phase == CLOSING) | (phase == HOLDING)


def current_from_action(action, task: Task, n_envs: int):
    """Affine map of the action in [-1, 1] to current in [0, I_max] (clipped)."""
    a = np.asarray(action, dtype=float).reshape(-1)
    if a.size != n_envs:
        raise ValueError(f"expected {n_envs} action value(s), got shape {np.shape(action)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {np.asarray(action).tolist()}")
    return task.config.I_max_A * 0.5 * (np.clip(a, -1.0, 1.0) + 1.0)


def advance(book: Book, prev_state: S.State, state: S.State, joule, task: Task, dt: float):
    """Bookkeeping for one control step; returns (book, reward, cost, terminated, cycle_done_mask, metrics).

    ``joule`` is the step's electrical energy from :func:`sma_grip_env.system.step_with_energy`.

    ``metrics`` holds per-cycle numbers (arrays; meaningful where cycle_done_mask).
    """
    cfg, w = task.config, task.config.reward
    fm = task.model.finger
    ex_prev = S.fg.tendon_excursion(S.fg.theta_from_q(prev_state.q), fm)
    ex = S.fg.tendon_excursion(S.fg.theta_from_q(state.q), fm)
    F, _ = S.tendon_force(task.model.delta0_m - ex, state.xi, task.model)
    T = state.T_K
    over = T > task.T_max_K
    cost = over.astype(float)
    phase = book.phase
    active = phase != DONE

    t_phase = book.t_phase + dt
    t_cycle = book.t_cycle + dt
    peak = np.maximum(book.peak_T, T)
    t_above = book.t_above + over * dt
    energy = book.energy + joule
    holding = phase == HOLDING
    closed_now = ex >= task.hold_m
    hold_force = book.hold_force + np.where(holding, F * dt, 0.0)
    hold_time = book.hold_time + np.where(holding, dt, 0.0)
    held_closed = book.held_closed + np.where(holding & closed_now, dt, 0.0)
    close_latency = book.close_latency

    new_phase = phase.copy()
    to_hold = (phase == CLOSING) & (ex >= task.closed_m)
    to_open = holding & (t_phase >= cfg.t_hold_s - 1e-9)
    opened = (phase == OPENING) & (ex <= task.open_m)
    close_latency = np.where(to_hold, t_cycle, close_latency)
    new_phase[to_hold] = HOLDING
    new_phase[to_open] = OPENING
    cycle = book.cycle + opened
    last = opened & (cycle >= cfg.n_cycles)
    new_phase[opened] = CLOSING
    new_phase[last] = DONE
    changed = new_phase != phase
    t_phase = np.where(changed, 0.0, t_phase)

    metrics = {
        "close_latency_s": close_latency.copy(),
        "open_latency_s": book.t_phase + dt,
        "cycle_time_s": t_cycle.copy(),
        "peak_temperature_C": peak - KELVIN_OFFSET,
        "time_above_T_max_s": t_above.copy(),
        "energy_J": energy.copy(),
        "grip_force_N": np.where(hold_time > 0, hold_force / np.maximum(hold_time, 1e-12), np.nan),
        "held_fraction": np.where(hold_time > 0, held_closed / np.maximum(hold_time, 1e-12), np.nan),
    }
    # reset per-cycle accumulators for the next cycle
    t_cycle = np.where(opened, 0.0, t_cycle)
    close_latency = np.where(opened, np.nan, close_latency)
    peak = np.where(opened, T, peak)
    zero = lambda a: np.where(opened, 0.0, a)  # noqa: E731
    t_above, energy, hold_force, hold_time, held_closed = map(zero, (t_above, energy, hold_force, hold_time, held_closed))

    damaged = T > task.T_damage_K
    terminated = last | damaged
    phi0 = potential(phase, book.cycle, ex_prev, prev_state.T_K, task)
    phi1 = potential(new_phase, cycle, ex, T, task)
    reward = -(w.time * dt
               + w.overheat * dt * np.maximum(T - task.T_max_K, 0.0) / 10.0
               + w.not_held * dt * (holding & ~closed_now)
               + w.energy * joule)
    reward = reward + (phi1 - phi0) - (w.damage + w.time * cfg.max_episode_s) * damaged
    reward = np.where(active, reward, 0.0)

    book = Book(phase=new_phase, t_phase=t_phase, cycle=cycle, t_cycle=t_cycle, close_latency=close_latency,
                peak_T=peak, t_above=t_above, energy=energy, hold_force=hold_force, hold_time=hold_time,
                held_closed=held_closed, ep_cost=book.ep_cost + cost, ep_return=book.ep_return + reward,
                ep_steps=book.ep_steps + 1)
    return book, reward, cost, terminated, opened, metrics


def step_info(book: Book, state: S.State, cost, current_A, done_cycle, metrics, i: int, final: bool) -> dict[str, Any]:
    """The info dict of env ``i`` after a step (the single env's info; the vector env's final_info)."""
    info: dict[str, Any] = {"cost": float(cost[i]), "episode_cost": float(book.ep_cost[i]),
                            "current_A": float(current_A[i]), "phase": PHASE_NAMES[int(book.phase[i])],
                            "temperature_C": float(state.T_K[i] - KELVIN_OFFSET)}
    if done_cycle[i]:
        info["cycle"] = {k: float(v[i]) for k, v in metrics.items()}
    if final:
        info["episode_metrics"] = episode_metrics(book, i)
    return info


def episode_metrics(book: Book, i: int) -> dict[str, float]:
    return {"cycles_completed": int(book.cycle[i]), "episode_cost": float(book.ep_cost[i]),
            "episode_return": float(book.ep_return[i]), "episode_steps": int(book.ep_steps[i])}
