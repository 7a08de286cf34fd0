"""The grip-cycle task (the env docstring; docs/controllers.md), batched: configuration, thresholds, bookkeeping, reward.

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
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .. import system as S
from ..params import KELVIN_OFFSET, ParameterError, Preset, Source, UnknownParameterError, load_preset
from ..params.base import check_fields
from ..physics._jit import njit

CLOSING, HOLDING, OPENING, DONE = 0, 1, 2, 3
PHASE_NAMES = ("closing", "holding", "opening", "done")


@dataclass(frozen=True)
class RewardWeights:
    """Per-second reward weights (the reward is a sum of rates times dt).

    The defaults are right for an agent with any discount factor: every step of an
    unfinished episode costs at least ``time * dt`` and nothing pays, so a clean finish after
    T steps (return ``-time dt (1 - gamma^T) / (1 - gamma)``) beats never finishing for every
    gamma in (0, 1]. The potential-based shaping is an opt-in: ``shaping`` /
    ``shaping_thermal`` > 0 need ``shaping_gamma`` set to the agent's discount (Ng et al.
    1999; the shaping term is ``shaping_gamma * phi' - phi``, and with a discount other than
    the agent's it pays about ``(shaping_gamma - gamma) phi`` per step for lingering in
    high-phi states). ``agents/train_ppo.py`` and ``configs/zoo/ppo.yml`` turn it on with the
    agent's gamma.
    """

    time: float = 1.0          # -time per second of an unfinished episode
    overheat: float = 2.0      # -overheat per second per 10 K above T_max
    not_held: float = 2.0      # -not_held per second while holding but not closed
    energy: float = 0.0        # -energy per joule of Joule heat
    shaping: float = 0.0       # potential-based shaping on closure progress (0 = off; opt-in: 1.0)
    shaping_thermal: float = 0.0  # potential-based shaping on wire temperature toward Af (0 = off; opt-in: 1.0)
    damage: float = 10.0       # one-off penalty when the damage temperature ends the episode,
                               # on top of time * max_episode_s (so that ending early never pays)
    shaping_gamma: float | None = None  # the agent's discount; required when shaping is on
    shaping_thermal_to: str = "Af"     # warmth 1 at this transformation temperature ("Af" or "As")

    def __post_init__(self) -> None:
        check_fields(self)  # types and ranges: params/limits.py REWARD
        if self.shaping_gamma is None:
            if self.shaping or self.shaping_thermal:
                raise ParameterError("reward.shaping_gamma: required when shaping or shaping_thermal is on; "
                                     "set it to the agent's discount factor (e.g. 0.99)")
        elif not 0.0 < self.shaping_gamma <= 1.0:
            raise ParameterError(f"reward.shaping_gamma: must be in (0, 1], got {self.shaping_gamma!r}")


@dataclass(frozen=True)
class Randomization:
    """Per-reset ranges (low, high) of the uncertain parameters; ``enabled`` False = off.

    Multipliers act on the preset's value; offsets are added (kelvin). One knob, one
    meaning: ``convection_scale`` multiplies ``thermal.convection_scale`` (the multiplier on
    the convection coefficient, whichever the law), ``resistance_scale`` the three
    resistances (R_ohm and both resistivities), ``T_amb_offset_K`` shifts T_amb_K and
    ``transformation_offset_K`` all four transformation temperatures.
    """

    enabled: bool = False
    convection_scale: tuple[float, float] = (0.8, 1.2)
    resistance_scale: tuple[float, float] = (0.9, 1.1)
    T_amb_offset_K: tuple[float, float] = (-5.0, 10.0)
    transformation_offset_K: tuple[float, float] = (-3.0, 3.0)

    def __post_init__(self) -> None:
        check_fields(self)  # types and ranges: params/limits.py RANDOMIZATION
        for name in RANDOMIZED:
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ParameterError(f"randomization.{name}: needs low <= high, got {(lo, hi)!r}")

    def corners(self):
        """Every corner of the box of ranges, as {name: value} (the sampled values are affine in
        them, and the preset's conditions are linear, so a box whose corners are valid is valid)."""
        for combo in itertools.product(*(getattr(self, name) for name in RANDOMIZED)):
            yield dict(zip(RANDOMIZED, combo))


RANDOMIZED = ("convection_scale", "resistance_scale", "T_amb_offset_K", "transformation_offset_K")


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
    action_repeat: int = 1                # physics steps per env step (the decision interval / dt_s)
    markov_observation: bool = False      # + relaxation state, cycles left, time left
    release_interlock: bool = False       # the release command cuts the current (the action is ignored)
    reward: RewardWeights = field(default_factory=RewardWeights)
    randomization: Randomization = field(default_factory=Randomization)

    def __post_init__(self) -> None:
        check_fields(self)  # types and ranges: params/limits.py TASK
        if not isinstance(self.reward, RewardWeights):
            raise ParameterError(f"reward: expected a mapping of weights (RewardWeights), got {self.reward!r}")
        if not isinstance(self.randomization, Randomization):
            raise ParameterError(f"randomization: expected True, False or a mapping of ranges, got "
                                 f"{self.randomization!r}")
        if not (0 < self.open_fraction < self.hold_fraction <= self.closed_fraction < 1):
            raise ParameterError("thresholds: need 0 < open_fraction < hold_fraction <= closed_fraction < 1")
        S.get_scene(self.scene)
        if self.action_repeat * self.dt_s > self.t_hold_s + 1e-12:
            raise ParameterError(f"action_repeat: the decision interval action_repeat * dt_s = "
                                 f"{self.action_repeat * self.dt_s:g} s must not exceed t_hold_s = {self.t_hold_s:g} s")

    @property
    def decision_s(self) -> float:
        """Simulated time per env step: ``action_repeat * dt_s``."""
        return self.action_repeat * self.dt_s

    @classmethod
    def from_kwargs(cls, **kw: Any) -> "TaskConfig":
        """Build from env keyword arguments; nested ``reward`` / ``randomization`` may be dicts."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(kw) - names
        if unknown:
            bad = sorted(unknown)
            # the wording of Python's own TypeError, which clients match (TorchRL's GymEnv drops frameskip on it)
            raise UnknownParameterError(f"unknown env argument(s): {', '.join(bad)} "
                                        f"(got an unexpected keyword argument {', '.join(map(repr, bad))})")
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
        raise UnknownParameterError(f"unknown {name} key(s): {', '.join(sorted(unknown))}")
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
    only logarithmically (77 % after 5 s, 80 % after 30 s on ``default``), so a threshold on
    the equilibrium would be out of reach.

    ``limits_from``: keep that task's T_max and T_damage (a randomized wire is held to the
    nominal constraint, so the cost means the same in every episode).
    """
    pre = preset or load_preset(config.preset)
    if limits_from is None:
        check_randomization(pre, config.randomization)
    base = None if limits_from is None else limits_from.preset.params
    try:
        if base is not None and S.same_mechanics(base, pre.params):
            # randomization touches the thermal and kinetic parameters only: the finger's
            # cold equilibrium and austenitic stroke (force law and flexures) are the same
            model = S.with_thermal_params(limits_from.model, pre.params)
            ex0, ex1 = limits_from.excursion_open_m, limits_from.excursion_full_m
        else:
            model = S.build_model(pre.params, config.scene)
            ex0 = float(S.fg.tendon_excursion(S.equilibrium_theta(0.0, model), model.finger))
            ex1 = float(S.fg.tendon_excursion(S.theta_after_holding(1.0, config.stroke_reference_s, model),
                                              model.finger))
    except (ParameterError, FloatingPointError) as exc:
        raise ParameterError(f"{_preset_label(pre)}: {exc}") from None
    if not ex1 > ex0 + 1e-3:
        raise ParameterError(f"{_preset_label(pre)}: the austenitic wire does not close the finger "
                             f"(excursion {ex0 * 1e3:.2f} -> {ex1 * 1e3:.2f} mm)")
    stroke = ex1 - ex0
    kin = pre.params.kinetics
    T_max = kin.Af_K + 30.0 if config.T_max_C is None else config.T_max_C + KELVIN_OFFSET
    T_dmg = T_max + 100.0 if config.T_damage_C is None else config.T_damage_C + KELVIN_OFFSET
    warm = (pre.params.thermal.T_amb_K, kin.Af_K if config.reward.shaping_thermal_to == "Af" else kin.As_K)
    if limits_from is not None:
        T_max, T_dmg = limits_from.T_max_K, limits_from.T_damage_K
        warm = (limits_from.warm_from_K, limits_from.warm_to_K)
    elif not T_dmg > T_max > kin.Af_K:
        raise ParameterError("temperatures: need T_damage_C > T_max_C > Af")
    return Task(config=config, preset=pre, model=model, excursion_open_m=ex0, excursion_full_m=ex1,
                closed_m=ex0 + config.closed_fraction * stroke, hold_m=ex0 + config.hold_fraction * stroke,
                open_m=ex0 + config.open_fraction * stroke, T_max_K=T_max, T_damage_K=T_dmg,
                warm_from_K=warm[0], warm_to_K=warm[1])


def _preset_label(pre: Preset) -> str:
    """``preset 'name' (overrides: thermal.R_ohm, ...)``: names the keys a user changed."""
    mine = sorted(k for k, src in pre.sources.items() if src.ref == "user override")
    return f"preset {pre.name!r}" + (f" (overrides: {', '.join(mine)})" if mine else "")


def draw(rnd: Randomization, rng: np.random.Generator) -> dict[str, float]:
    """One draw of the randomized values (:data:`RANDOMIZED`, in that order, uniform in their ranges)."""
    return {name: float(rng.uniform(*getattr(rnd, name))) for name in RANDOMIZED}


def sample_preset(base: Preset, rnd: Randomization, rng: np.random.Generator) -> tuple[Preset, dict[str, float]]:
    """Draw one randomized preset (validated like any preset) and the sampled values."""
    s = draw(rnd, rng)
    return randomized_preset(base, s), s


def check_randomization(base: Preset, rnd: Randomization) -> None:
    """Raise :class:`ParameterError` unless every corner of the ranges gives a valid preset
    (then every draw does: see :meth:`Randomization.corners`)."""
    for corner in rnd.corners():
        try:
            randomized_preset(base, corner)
        except ParameterError as exc:
            at = ", ".join(f"{k}={v:g}" for k, v in corner.items())
            raise ParameterError(f"randomization: at the corner {at} of preset {base.name!r}: {exc}") from None


_RANDOMIZED = Source("domain randomization", "assumed", "drawn at reset from TaskConfig.randomization")


def randomized_values(th, kin, s: dict[str, float]) -> tuple[dict[str, float], dict[str, float]]:
    """The thermal and kinetics parameter values of the draw ``s`` on the blocks ``th``,
    ``kin`` (the one definition of what each knob changes, :class:`Randomization`)."""
    d = s["transformation_offset_K"]
    thv = {"convection_scale": th.convection_scale * s["convection_scale"],  # on either convection law
           "R_ohm": th.R_ohm * s["resistance_scale"],
           "resistivity_M_ohm_m": th.resistivity_M_ohm_m * s["resistance_scale"],
           "resistivity_A_ohm_m": th.resistivity_A_ohm_m * s["resistance_scale"],
           "T_amb_K": th.T_amb_K + s["T_amb_offset_K"]}
    kinv = {"As_K": kin.As_K + d, "Af_K": kin.Af_K + d, "Ms_K": kin.Ms_K + d, "Mf_K": kin.Mf_K + d}
    return thv, kinv


def randomized_preset(base: Preset, s: dict[str, float]) -> Preset:
    """The preset with the randomized values ``s`` (see :class:`Randomization`) applied.

    Built with ``dataclasses.replace`` (the blocks' own checks run on every draw, as for any
    preset) rather than :func:`override`, whose key checks a draw of known keys does not need."""
    th, kin = base.params.thermal, base.params.kinetics
    thv, kinv = randomized_values(th, kin, s)
    params = dataclasses.replace(base.params, thermal=dataclasses.replace(th, **thv),
                                 kinetics=dataclasses.replace(kin, **kinv))
    sources = {**base.sources, **{f"thermal.{k}": _RANDOMIZED for k in thv},
               **{f"kinetics.{k}": _RANDOMIZED for k in kinv}}
    return Preset(name=f"{base.name}+randomized", params=params, sources=sources)


# ------------------------------------------------------------------ bookkeeping
# The task logic below is compiled (numba) scalar code: :func:`advance_1` is the one
# implementation of phases, cycle metrics, cost, reward and termination; the compiled env
# step (:mod:`sma_grip_env.envs.kernel`) calls it per env, and :func:`advance`,
# :func:`potential` and :func:`progress` are array wrappers around the same functions.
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


# The compiled code keeps a Book as one float row and one int row per env (these layouts).
BOOK_INT = ("phase", "cycle", "ep_steps")
BOOK_FLOAT = tuple(f for f in Book._fields if f not in BOOK_INT)
(B_T_PHASE, B_T_CYCLE, B_CLOSE_LATENCY, B_PEAK_T, B_T_ABOVE, B_ENERGY, B_HOLD_FORCE, B_HOLD_TIME, B_HELD_CLOSED,
 B_EP_COST, B_EP_RETURN) = range(len(BOOK_FLOAT))
I_PHASE, I_CYCLE, I_EP_STEPS = range(len(BOOK_INT))
# per-cycle metrics (info["cycle"]) in this order
METRICS = ("close_latency_s", "open_latency_s", "cycle_time_s", "peak_temperature_C", "time_above_T_max_s",
           "energy_J", "grip_force_N", "held_fraction")
# one output row per env and step: reward, cost, flags, current, temperature, episode cost, the new
# phase, then the cycle metrics (valid where cycle_done)
OUTPUTS = ("reward", "cost", "terminated", "truncated", "cycle_done", "current_A", "temperature_C", "episode_cost",
           "phase", *METRICS)
O_REWARD, O_COST, O_TERMINATED, O_TRUNCATED, O_CYCLE_DONE, O_CURRENT, O_TEMPERATURE_C, O_EPISODE_COST, O_PHASE = range(9)
O_METRICS = 9


class TaskK(NamedTuple):
    """The numbers of a :class:`Task` that the compiled bookkeeping reads (all float)."""

    excursion_open_m: float
    closed_m: float
    hold_m: float
    open_m: float
    T_max_K: float
    T_damage_K: float
    warm_from_K: float
    warm_to_K: float
    t_hold_s: float
    n_cycles: float
    max_episode_s: float
    dt_s: float
    I_max_A: float
    # the reward weights: reward.<key> of RewardWeights, with the unit each is applied per (advance_1)
    reward_time_per_s: float               # reward.time: per second of an unfinished episode
    reward_overheat_per_s_per_10K: float   # reward.overheat: per second per 10 K above T_max
    reward_not_held_per_s: float           # reward.not_held: per second holding below the hold threshold
    reward_energy_per_J: float             # reward.energy: per joule of Joule heat
    reward_shaping: float                  # reward.shaping: weight of the closure potential (unitless)
    reward_shaping_thermal: float          # reward.shaping_thermal: weight of the warmth potential (unitless)
    reward_damage: float                   # reward.damage: one-off, when the damage temperature ends the episode
    reward_shaping_gamma: float            # reward.shaping_gamma: the agent's discount (1.0 when None)


def task_k(task: Task, dt: float | None = None) -> TaskK:
    cfg, w = task.config, task.config.reward
    return TaskK(*(float(v) for v in (
        task.excursion_open_m, task.closed_m, task.hold_m, task.open_m, task.T_max_K, task.T_damage_K,
        task.warm_from_K, task.warm_to_K, cfg.t_hold_s, cfg.n_cycles, cfg.max_episode_s,
        cfg.dt_s if dt is None else dt, cfg.I_max_A, w.time, w.overheat, w.not_held, w.energy, w.shaping,
        w.shaping_thermal, w.damage, 1.0 if w.shaping_gamma is None else w.shaping_gamma)))


def new_book(B: int, T_K) -> Book:
    z = np.zeros(B)
    return Book(phase=np.zeros(B, dtype=np.int64), t_phase=z.copy(), cycle=np.zeros(B, dtype=np.int64),
                t_cycle=z.copy(), close_latency=np.full(B, np.nan), peak_T=np.array(T_K, dtype=float).copy(),
                t_above=z.copy(), energy=z.copy(), hold_force=z.copy(), hold_time=z.copy(),
                held_closed=z.copy(), ep_cost=z.copy(), ep_return=z.copy(), ep_steps=np.zeros(B, dtype=np.int64))


def book_rows(book: Book) -> tuple[np.ndarray, np.ndarray]:
    """The (B, len(BOOK_FLOAT)) float and (B, len(BOOK_INT)) int arrays of a Book (copies)."""
    bf = np.stack([np.asarray(getattr(book, f), dtype=float).reshape(-1) for f in BOOK_FLOAT], axis=-1)
    bi = np.stack([np.asarray(getattr(book, f), dtype=np.int64).reshape(-1) for f in BOOK_INT], axis=-1)
    return bf, bi


def book_views(bf: np.ndarray, bi: np.ndarray) -> Book:
    """A Book whose fields are column views of the row arrays (no copy)."""
    cols = {f: bf[:, j] for j, f in enumerate(BOOK_FLOAT)} | {f: bi[:, j] for j, f in enumerate(BOOK_INT)}
    return Book(**cols)


@njit
def progress_1(excursion_m, tkk):
    """Normalized closure: 0 at the cold equilibrium, 1 at the closed threshold."""
    return (excursion_m - tkk.excursion_open_m) / (tkk.closed_m - tkk.excursion_open_m)


@njit
def potential_1(phase, cycle, excursion_m, T_K, tkk):
    """Shaping potential phi of one env (see :func:`potential`)."""
    p = min(max(progress_1(excursion_m, tkk), -0.5), 1.5)
    warm = min(max((T_K - tkk.warm_from_K) / (tkk.warm_to_K - tkk.warm_from_K), 0.0), 1.0)
    u = tkk.reward_shaping * p + tkk.reward_shaping_thermal * warm
    C = 2.0 * (tkk.reward_shaping + tkk.reward_shaping_thermal)
    if phase == DONE:
        return C * (tkk.n_cycles + 1.0)
    base = C * cycle
    if phase == OPENING:
        return base + C - u
    return base + u


@njit
def grip_command_1(phase):
    return phase == CLOSING or phase == HOLDING


@njit
def current_1(action, tkk):
    """Affine map of the action in [-1, 1] to current in [0, I_max] (clipped)."""
    return tkk.I_max_A * 0.5 * (min(max(action, -1.0), 1.0) + 1.0)


@njit
def advance_1(tkk, bf, bi, ex_prev, T_prev, ex, F, T, joule, out):
    """Bookkeeping of one env for one control step, in place.

    ``bf``/``bi``: the env's book rows (:data:`BOOK_FLOAT`, :data:`BOOK_INT`); ``ex_prev``,
    ``T_prev``: tendon excursion and temperature before the step; ``ex``, ``F``, ``T``
    after it; ``joule``: the step's electrical energy. Writes reward, cost, terminated and
    cycle_done, the new phase, and the cycle's metrics when one completed, into ``out``
    (:data:`OUTPUTS`).
    """
    dt = tkk.dt_s
    phase = bi[I_PHASE]
    cycle0 = bi[I_CYCLE]
    over = T > tkk.T_max_K
    cost = 1.0 if over else 0.0
    active = phase != DONE

    open_latency = bf[B_T_PHASE] + dt
    t_phase = open_latency
    t_cycle = bf[B_T_CYCLE] + dt
    peak = max(bf[B_PEAK_T], T)
    t_above = bf[B_T_ABOVE] + (dt if over else 0.0)
    energy = bf[B_ENERGY] + joule
    holding = phase == HOLDING
    closed_now = ex >= tkk.hold_m
    hold_force = bf[B_HOLD_FORCE] + (F * dt if holding else 0.0)
    hold_time = bf[B_HOLD_TIME] + (dt if holding else 0.0)
    held_closed = bf[B_HELD_CLOSED] + (dt if holding and closed_now else 0.0)
    close_latency = bf[B_CLOSE_LATENCY]

    new_phase = phase
    if phase == CLOSING and ex >= tkk.closed_m:
        close_latency = t_cycle
        new_phase = HOLDING
    if holding and t_phase >= tkk.t_hold_s - 1e-9:
        new_phase = OPENING
    opened = phase == OPENING and ex <= tkk.open_m
    cycle = cycle0 + (1 if opened else 0)
    last = opened and cycle >= tkk.n_cycles
    if opened:
        new_phase = DONE if last else CLOSING
    if new_phase != phase:
        t_phase = 0.0

    if opened:
        out[O_METRICS + 0] = close_latency
        out[O_METRICS + 1] = open_latency
        out[O_METRICS + 2] = t_cycle
        out[O_METRICS + 3] = peak - KELVIN_OFFSET
        out[O_METRICS + 4] = t_above
        out[O_METRICS + 5] = energy
        out[O_METRICS + 6] = hold_force / max(hold_time, 1e-12) if hold_time > 0 else np.nan
        out[O_METRICS + 7] = held_closed / max(hold_time, 1e-12) if hold_time > 0 else np.nan
        # reset the per-cycle accumulators for the next cycle
        t_cycle = 0.0
        close_latency = np.nan
        peak = T
        t_above = 0.0
        energy = 0.0
        hold_force = 0.0
        hold_time = 0.0
        held_closed = 0.0

    damaged = T > tkk.T_damage_K
    phi0 = potential_1(phase, cycle0, ex_prev, T_prev, tkk)
    phi1 = potential_1(new_phase, cycle, ex, T, tkk)
    reward = -(tkk.reward_time_per_s * dt
               + tkk.reward_overheat_per_s_per_10K * dt * max(T - tkk.T_max_K, 0.0) / 10.0
               + tkk.reward_not_held_per_s * dt * (1.0 if holding and not closed_now else 0.0)
               + tkk.reward_energy_per_J * joule)
    reward = reward + (tkk.reward_shaping_gamma * phi1 - phi0) \
        - (tkk.reward_damage + tkk.reward_time_per_s * tkk.max_episode_s) * (1.0 if damaged else 0.0)
    if not active:
        reward = 0.0

    bi[I_PHASE] = new_phase
    bi[I_CYCLE] = cycle
    bi[I_EP_STEPS] += 1
    bf[B_T_PHASE] = t_phase
    bf[B_T_CYCLE] = t_cycle
    bf[B_CLOSE_LATENCY] = close_latency
    bf[B_PEAK_T] = peak
    bf[B_T_ABOVE] = t_above
    bf[B_ENERGY] = energy
    bf[B_HOLD_FORCE] = hold_force
    bf[B_HOLD_TIME] = hold_time
    bf[B_HELD_CLOSED] = held_closed
    bf[B_EP_COST] += cost
    bf[B_EP_RETURN] += reward
    out[O_REWARD] = reward
    out[O_COST] = cost
    out[O_TERMINATED] = 1.0 if (last or damaged) else 0.0
    out[O_CYCLE_DONE] = 1.0 if opened else 0.0
    out[O_EPISODE_COST] = bf[B_EP_COST]
    out[O_PHASE] = new_phase


@njit
def _advance_many(tkk, bf, bi, ex_prev, T_prev, ex, F, T, joule, out):
    for e in range(bf.shape[0]):
        advance_1(tkk, bf[e], bi[e], ex_prev[e], T_prev[e], ex[e], F[e], T[e], joule[e], out[e])


@njit
def _potential_many(phase, cycle, ex, T, tkk, out):
    for e in range(out.shape[0]):
        out[e] = potential_1(phase[e], cycle[e], ex[e], T[e], tkk)


def _flat(a, dtype=float):
    return np.ascontiguousarray(np.asarray(a, dtype=dtype).reshape(-1))


def progress(excursion_m, task: Task):
    """Normalized closure: 0 at the cold equilibrium, 1 at the closed threshold (the compiled
    :func:`progress_1` applied to an array)."""
    ex = np.asarray(excursion_m, dtype=float)
    return progress_1(ex, task_k(task)) if ex.ndim else float(progress_1(float(ex), task_k(task)))


def potential(phase, cycle, excursion_m, T_K, task: Task):
    """Shaping potential phi, increasing along a good cycle and never dropping at a phase change.

    With u = shaping * closure_progress + shaping_thermal * warmth (warmth 0 at the nominal
    ambient, 1 at the nominal Af and above (``shaping_thermal_to="As"``: As, the ramp before
    issue 13): the shaping leads the wire to where it has
    transformed and says nothing about heating further — the time-optimal pulse peaks just
    above Af (docs/controllers.md); while releasing, every kelvin the wire cools from Af pays,
    where a ramp that ended at As left the first seconds of the cooling unpaid and taught
    policies to keep a holding current on, docs/ppo.md) and C = 2 (shaping + shaping_thermal):
    gripping phi = C k + u; releasing phi = C k + C - u (k = completed cycles); done
    phi = C (n_cycles + 1). Heating and closing while gripping, cooling and opening while
    releasing and completing cycles all raise phi; as phi depends only on the env state,
    the shaping ``shaping_gamma * phi' - phi`` with the agent's discount leaves the optimal
    policy unchanged (Ng et al. 1999). Off by default (both weights 0: phi = 0).
    (Array wrapper of the compiled :func:`potential_1`.)
    """
    shape = np.broadcast_shapes(*(np.shape(a) for a in (phase, cycle, excursion_m, T_K)))
    ph, cy, ex, T = (np.broadcast_to(a, shape) for a in (phase, cycle, excursion_m, T_K))
    out = np.empty(int(np.prod(shape)))
    _potential_many(_flat(ph, np.int64), _flat(cy, np.int64), _flat(ex), _flat(T), task_k(task), out)
    return out.reshape(shape)


@njit
def _grip_many(phase, out):
    for e in range(phase.shape[0]):
        out[e] = grip_command_1(phase[e])


def grip_command(phase):
    """True where the grip command is on (closing or holding); array wrapper of :func:`grip_command_1`."""
    ph = np.asarray(phase)
    out = np.empty(ph.size, dtype=bool)
    _grip_many(_flat(ph, np.int64), out)
    return out.reshape(ph.shape)


def advance(book: Book, prev_state: S.State, state: S.State, joule, task: Task, dt: float):
    """Bookkeeping for one control step; returns (book, reward, cost, terminated, cycle_done_mask, metrics).

    Array wrapper of the compiled :func:`advance_1` (the input book is not modified).
    ``joule`` is the step's electrical energy from :func:`sma_grip_env.system.step_with_energy`.
    ``metrics`` holds per-cycle numbers (arrays; meaningful where cycle_done_mask).
    """
    fm = task.model.finger
    ex_prev = S.fg.tendon_excursion(S.fg.theta_from_q(prev_state.q), fm)
    ex = S.fg.tendon_excursion(S.fg.theta_from_q(state.q), fm)
    F, _ = S.tendon(ex, state.xi, task.model)
    bf, bi = book_rows(book)
    B = bf.shape[0]
    out = np.full((B, len(OUTPUTS)), np.nan)
    _advance_many(task_k(task, dt), bf, bi, _flat(ex_prev), _flat(prev_state.T_K), _flat(ex), _flat(F),
                  _flat(state.T_K), _flat(np.broadcast_to(joule, (B,))), out)
    done = out[:, O_CYCLE_DONE] > 0.5
    metrics = {k: out[:, O_METRICS + j].copy() for j, k in enumerate(METRICS)}
    return (book_views(bf, bi), out[:, O_REWARD].copy(), out[:, O_COST].copy(), out[:, O_TERMINATED] > 0.5,
            done, metrics)


_PHASE_INDEX = tuple(np.int64(k) for k in range(len(PHASE_NAMES)))
"""The phases' indices as numpy scalars, made once (numpy's int64 from a float costs ~0.7 µs, a
fifth of the single env's Python per step)."""


def step_info(book: Book, out_row, i: int, final: bool) -> dict[str, Any]:
    """The info dict of env ``i`` after a step (the vector env's final_info), from its output row
    (:data:`OUTPUTS`) as a list of floats."""
    info = info_1(out_row[O_COST], out_row[O_EPISODE_COST], out_row[O_CURRENT], int(out_row[O_PHASE]),
                  out_row[O_TEMPERATURE_C])
    if out_row[O_CYCLE_DONE]:
        info["cycle"] = dict(zip(METRICS, out_row[O_METRICS:]))
    if final:
        info["episode_metrics"] = episode_metrics(book, i)
    return info


def info_1(cost: float, episode_cost: float, current_A: float, phase: int, temperature_C: float) -> dict[str, Any]:
    """A step's info keys (the single env's info, each final_info of the vector env):
    numpy scalars (float64 is a Python float subclass) and the phase as its index in
    PHASE_NAMES; readers of info keys such as TorchRL's need a dtype, and cannot batch strings."""
    f64 = np.float64
    return {"cost": f64(cost), "episode_cost": f64(episode_cost), "current_A": f64(current_A),
            "phase": _PHASE_INDEX[phase], "temperature_C": f64(temperature_C)}


def episode_metrics(book: Book, i: int) -> dict[str, float]:
    return {"cycles_completed": int(book.cycle[i]), "episode_cost": float(book.ep_cost[i]),
            "episode_return": float(book.ep_return[i]), "episode_steps": int(book.ep_steps[i])}
