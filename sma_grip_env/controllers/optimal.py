"""The time-optimal yardstick: a model-based controller that plans each cycle's current
schedule on the exact env model (the task's "physical limit"). See docs/controllers.md.

Method (direct optimization over switching times and levels)
--------------------------------------------------------------
The cycle time is ``close latency + t_hold + open latency``; ``t_hold`` is fixed by the
task, the release command comes ``t_hold`` after the finger first reaches the closed
threshold, and the opening is passive (cooling), so current after release cannot shorten
this cycle — but the next grip command follows the open crossing at once, and heat put in
just before it starts the next cycle warmer (the pre-heat, item 6). What the schedule
decides is how fast the finger closes, how hot (and how austenitic) the wire is at
release, and how warm the next cycle starts. The schedule family (the task's physical limit:
heat at full current, hold at the lowest temperature that keeps the finger closed, cut
the current at release):

1. full current ``I_max`` from the grip command for ``t_on`` (a continuous switching
   time: whole steps and one step with the Joule heat of the remaining fraction);
2. then ``level * I_max`` for ``t_level`` (stage 2 only; 0 in stage 1);
3. then, until the finger is closed, regulation at ``T_close`` (None = no current): each
   step the current whose exact thermal step (the simulator's own sub-steps: enthalpy
   balance with latent heat, R(xi), Churchill–Chu convection) ends at ``T_close``
   (bisection on i², capped at ``I_max``). With ``t_on = 0`` this is a thermostat at
   ``T_close`` — what closes the calibrated finger fastest without overheating: its
   hysteretic flexures close by creep, and full current alone overheats the wire before
   the finger is closed;
4. then, while holding, the same regulation at ``T_hold`` (None = no hold current). The
   options lie around ``T_hold*``, the lowest temperature that keeps the finger closed by
   the static equilibrium: the cooling curve Mf -> Ms at the austenite fraction whose
   equilibrium is the hold threshold (:func:`hold_temperature_K`; conservative for the
   hysteretic flexures, whose return branch lies below the equilibrium);
5. no current from the release command on, but
6. the pre-heat: ``I_max`` from ``pre_start_s`` after the release command for ``pre_s``
   (continuous, partial steps with the Joule heat of their fraction), searched only when
   another cycle follows in the episode and the env lets current through while releasing
   (not with ``release_interlock``). The wire warms below As, where xi is frozen, while the
   finger's lag keeps it moving to the open threshold.

Every candidate is simulated by the env core's own compiled transition
(:func:`sma_grip_env.envs.kernel.transition_1`: the physics step and the bookkeeping that the
env step runs) on the env's packed parameters, at the env's ``dt`` from the env's actual
state at the grip command, the candidates held as env rows of the kernel's buffers and
stepped together in one compiled loop (:func:`rollout`, :func:`_rollout_kernel`).
Objective: the cycle time the env will measure (whole steps), ties broken by the open
threshold crossing interpolated within the step. Constraints: ``T <= T_max`` on every
step, the finger above the hold threshold on every step of the hold, closed within the
horizon. Candidates that violate a constraint, can no longer close (heating over and no
progress for 0.3 s) or are already slower than the best finished candidate are dropped
(branch and bound).

Search (:func:`plan_cycle`): a probe (regulation at ``T_max - 1 K`` from the start: the
fastest closing) gives ``t_full``, the time to closed. Stage 1 — (a) a grid of 24 ``t_on``
on [0.4 t_full, t_full + 0.25 s] without regulation while closing and (b) 9 ``T_close``
on [As, T_max - 1 K] with ``t_on = 0``, without hold current, and with the ``T_hold``
options (T_hold* - 1, - 0.3, + 0, + 0.5 K) when the wire gets that cold while gripping or
a candidate drops the finger in the hold; then three rounds of an 11-point grid around the
best of the winning family's parameter (``t_on`` or ``T_close``), each 5x finer. Stage 2,
only when the hold constraint limits the cycle (the hold current is used, or the finger
comes within 25 % of (closed - hold) of the hold threshold):
``scipy.optimize.differential_evolution`` (vectorized, population 32, 30 generations,
seeded with the stage-1 optimum) over (t_on, level, t_level, T_close, T_hold option). The
Family (a)'s knife edge (the shortest pulse that still closes is the fastest cycle) is then
bisected below the best ``t_on`` (:data:`N_EDGE` rounds). Pre-heat (opt-in,
``OptimalController(preheat=True)``: ~2.7x the planning CPU of a nominal episode; the default
plans the bound of the ``release_interlock`` MDP, which on the default env is also the plain
env's, docs/controllers.md; ``next_plan`` given: :func:`_search_preheat`): this cycle's time plus the next cycle's planned time from the
state at the crossing, over leads before the crossing and pulse lengths. The result is the
cycle-time lower bound that the controller reports (``plans``, ``last_plan``;
``cycle_time_bound_s_mean`` in the evaluation): the mean over an episode's cycles, each
measured with the pre-heat that the previous cycle's plan put in.

Receding horizon: every cycle is planned from the state at its own grip command (later
cycles start warm), so multi-cycle episodes and randomized parameters (read per episode
from the env) are handled; plans are cached by (parameter set, config, start state).

Execution replays the planned currents open loop by the cycle clock; because the plan
was simulated with the same model, dt and start state, the env reproduces it exactly.
This controller is an oracle (it reads the simulator state, see
:class:`~sma_grip_env.controllers.base.EnvHandle`); with a bare ``Task`` it rebuilds the
state from the observation (float32; the flexure relaxation state, if any, is assumed
relaxed), which is only approximately exact.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from .. import system as S
from ..envs import kernel as K
from ..envs import task as tk
from ..params import KELVIN_OFFSET
from ..params.base import ParameterError
from ..physics import finger as fg
from ..physics import thermal
from ..physics.tendon import tendon_1
from ..physics._jit import borrowed, njit
from .base import OBS_T_C, OBS_XI, OPENING, Controller

STUCK_S = 0.3            # closing: drop a candidate whose finger has not advanced ...
STUCK_M = 1e-7           # ... by more than this (m) for STUCK_S after the heating pulse
STUCK_HEATING_K = 1e-3   # (a wire still warming by more than this per step is not stuck)
HORIZON_S = 60.0         # longest cycle considered
N_TON = 24               # coarse t_on grid on [0.4 t_full, t_full + 0.25 s] (t_full: full current to closed)
T_ON_RANGE = (0.4, 0.25)
HOLD_MARGINS_K = (-1.0, -0.3, 0.0, 0.5)   # T_hold options around T_hold* (plus "no hold")
N_ZOOM = 3               # refinement rounds ...
N_FINE = 11              # ... of this many t_on points, each 5x finer
N_EDGE = 4               # then rounds of bisection of the knife edge below the best pulse ...
N_EDGE_POINTS = 8        # ... with this many interior points each (interval / 9 per round)
HOLD_ACTIVE_FRACTION = 0.25   # stage 2 when the hold margin is below this part of (closed - hold)
N_THERMOSTAT = 9         # thermostat-like T_hold options on [As, T_max - 1 K] (hysteretic flexures)
T_LEVEL_SPAN = 3.0       # stage 2: t_level up to this many t_full (+ t_hold)
PRE_LEADS_STEPS = (1, 2, 3, 5, 8, 12, 16, 20, 25, 30, 40, 50)   # pre-heat: leads before the open crossing (steps)
PRE_DELAYS_STEPS = (0, 1)      # crossing delays (steps) whose most-heating pre-heat is planned through
N_PRE_EDGE = 3                 # bisection rounds of the lead at the delay boundary ...
N_PRE_EDGE_POINTS = 6          # ... with this many interior points
DE_POP = 32              # differential evolution: population ...
DE_GENERATIONS = 30      # ... and generations


# ------------------------------------------------------------------ exact hold current
@njit
def _thermal_next_1(th, kin, T, xi, i, h, n_sub, linear, F):
    """Wire temperature after one control step at constant current i (the kernel's
    thermal sub-steps, parameter set 0), the transformation temperatures stress-shifted by
    the tendon force F held over the step (docs/model.md §3.2; the kernel updates F each
    sub-step, so with a shift this is the regulation's estimate, and every candidate is then
    simulated exactly)."""
    return thermal.substeps_1(th, kin, 0, T, xi, i, h, n_sub, kin.stress_shift_A_K_per_N[0] * F,
                              kin.stress_shift_M_K_per_N[0] * F, linear)[0]


@njit
def _hold_current_1(th, kin, T, xi, F, target, I_max, h, n_sub, linear):
    """The smallest current in [0, I_max] whose step ends at T >= target (0 for no target)."""
    if not np.isfinite(target):
        return 0.0
    if _thermal_next_1(th, kin, T, xi, 0.0, h, n_sub, linear, F) >= target:
        return 0.0
    if _thermal_next_1(th, kin, T, xi, I_max, h, n_sub, linear, F) <= target:
        return I_max
    a = 0.0
    b = I_max * I_max
    for _ in range(50):
        m = 0.5 * (a + b)
        if _thermal_next_1(th, kin, T, xi, math.sqrt(m), h, n_sub, linear, F) < target:
            a = m
        else:
            b = m
    return math.sqrt(b)


# ------------------------------------------------------------------ candidate rollouts
class Rollout(NamedTuple):
    """Per candidate (arrays of length B): env-measured cycle metrics, inf/nan if infeasible."""

    cycle_time_s: np.ndarray
    score_s: np.ndarray           # cycle time with the open crossing interpolated within the step
    close_latency_s: np.ndarray
    open_latency_s: np.ndarray
    peak_temperature_C: np.ndarray
    energy_J: np.ndarray
    feasible: np.ndarray
    hold_engaged: np.ndarray      # the hold regulation applied current at some step
    hold_margin_m: np.ndarray     # min over the hold of (excursion - hold threshold)
    min_T_after_K: np.ndarray     # lowest temperature while gripping after the heating pulse
    hold_failed: np.ndarray       # dropped because the finger fell below the hold threshold
    first_close_s: np.ndarray     # grip command -> closed threshold, even if the candidate fails later
    currents_A: list[np.ndarray] | None   # applied currents per step (record=True)
    end_state: S.State            # the state at the open crossing (the next grip command; nan if not finished)


# the schedule columns of :func:`_rollout_kernel` and its per-candidate results
(C_T_ON, C_T_END, C_LEVEL, C_T_CLOSE, C_T_HOLD, C_PRE0, C_PRE1, C_OFFSET) = range(8)
R_FIELDS = ("cycle_time_s", "score_s", "close_latency_s", "open_latency_s", "peak_temperature_C", "energy_J",
            "hold_engaged", "hold_margin_m", "min_T_after_K", "hold_failed", "first_close_s")
(R_CT, R_SCORE, R_CL, R_OL, R_PK, R_EN, R_ENGAGED, R_MARGIN, R_MIN_T, R_HOLD_FAILED, R_FC) = range(len(R_FIELDS))


@njit
def _overlap_1(a0, a1, b0, b1):
    d = min(a1, b1) - max(a0, b0)
    return d if d > 0.0 else 0.0


@njit
def _rollout_kernel(P, Pe, X, XI, sched, bound, max_steps, prune, record, rec, n_rec, res):
    """Every candidate of :func:`rollout` through one cycle, step by step together (the
    pruning bound is shared). ``X`` / ``XI``: one env row per candidate in the env kernel's
    layout (:class:`sma_grip_env.envs.kernel.Buffers`, the start state and a new book), ``P`` /
    ``Pe`` the env's packed parameters (:func:`sma_grip_env.envs.kernel.pack_shared`, one
    parameter set). Each step: the candidate's current (its schedule, the hold regulation's
    exact current, the pre-heat), the env core's transition
    (:func:`sma_grip_env.envs.kernel.transition_1`: the env's physics step and bookkeeping,
    a one-cycle task), then the planner's constraints. Writes ``res`` (B, len(R_FIELDS)), the
    rows of ``X`` (each candidate's last state: at the open crossing when it finished) and,
    with ``record``, the currents (``rec``, ``n_rec``). Returns 0, or 1 if a current was not
    finite."""
    # (borrowed: the candidates' row views and the force table, a view of P, count no references)
    P, X, XI, sched, res = borrowed(P), borrowed(X), borrowed(XI), borrowed(sched), borrowed(res)
    fm, fo, tkk, stp = K._shared_params(P)
    th, kin = K._env_params(Pe, 0)
    B = X.shape[0]
    dt = tkk.dt_s
    I_max = tkk.I_max_A
    n_sub = stp.n_substeps
    linear = stp.linear_thermal
    h_sub = dt / n_sub
    ex_prev = np.empty(B)
    ex_best = np.empty(B)
    k_best = np.zeros(B, dtype=np.int64)
    dead = np.zeros(B, dtype=np.bool_)
    ids = np.arange(B)
    for e in range(B):
        ex_prev[e] = K._excursion(X[e], fm.r_m)
        ex_best[e] = ex_prev[e]
        res[e, R_CT] = math.inf
        res[e, R_SCORE] = math.inf
        res[e, R_MARGIN] = math.inf
        res[e, R_MIN_T] = math.inf
        for f in (R_CL, R_OL, R_PK, R_EN, R_FC):
            res[e, f] = np.nan
        res[e, R_ENGAGED] = 0.0
        res[e, R_HOLD_FAILED] = 0.0
    best = bound
    n = B
    for k in range(max_steps):
        if n == 0:
            break
        t0 = k * dt
        t1 = (k + 1) * dt
        for a in range(n):
            e = ids[a]
            s = sched[e]
            x = X[e]
            bf = x[K.X_BOOK:K.X_ACTION]
            bi = XI[e]
            oe = x[K.X_OUT:]
            phase = bi[tk.I_PHASE]
            o_full = _overlap_1(t0, t1, 0.0, s[C_T_ON])
            o_lev = _overlap_1(t0, t1, s[C_T_ON], s[C_T_END])
            heat = I_max * math.sqrt((o_full + s[C_LEVEL] * s[C_LEVEL] * o_lev) / dt)
            af = t0 >= s[C_T_END] - 1e-9
            grip = tk.grip_command_1(phase)
            T_prev = x[K.X_T]
            if grip:
                if af:
                    Tc = s[C_T_CLOSE]
                    target = Tc if (phase == tk.CLOSING and np.isfinite(Tc)) else s[C_T_HOLD]
                    F_now = tendon_1(ex_prev[e], x[K.X_XI], fo)[0]
                    cur = _hold_current_1(th, kin, T_prev, x[K.X_XI], F_now, target, I_max, h_sub, n_sub, linear)
                    if cur > 0.0:
                        res[e, R_ENGAGED] = 1.0
                    res[e, R_MIN_T] = min(res[e, R_MIN_T], T_prev)
                else:
                    cur = heat
            elif phase == tk.OPENING:
                tp = bf[tk.B_T_PHASE]
                cur = I_max * math.sqrt(_overlap_1(tp, tp + dt, s[C_PRE0], s[C_PRE1]) / dt)
            else:
                cur = 0.0
            if not math.isfinite(cur):
                return 1
            if record:
                rec[e, n_rec[e]] = cur
                n_rec[e] += 1
            finite, ex, _ = K.transition_1(x, bi, cur, th, kin, fm, fo, tkk, stp, oe)
            T1 = x[K.X_T]
            new_phase = bi[tk.I_PHASE]
            if phase == tk.CLOSING and new_phase == tk.HOLDING:
                res[e, R_FC] = bf[tk.B_CLOSE_LATENCY]
            in_hold = phase == tk.HOLDING
            if in_hold:
                res[e, R_MARGIN] = min(res[e, R_MARGIN], ex - tkk.hold_m)
            d = T1 > tkk.T_max_K or not finite
            if in_hold and ex < tkk.hold_m:
                res[e, R_HOLD_FAILED] = 1.0
                d = True
            if (ex > ex_best[e] + STUCK_M) or (T1 > T_prev + STUCK_HEATING_K):
                ex_best[e] = max(ex, ex_best[e])
                k_best[e] = k
            if new_phase == tk.CLOSING and af and (k - k_best[e]) * dt > STUCK_S:
                d = True
            done = oe[tk.O_CYCLE_DONE] > 0.5
            if done and not d:
                ct = oe[tk.O_METRICS + 2]
                res[e, R_CT] = ct
                frac = (tkk.open_m - ex) / max(ex_prev[e] - ex, 1e-15)
                res[e, R_SCORE] = ct - dt * min(max(frac, 0.0), 1.0)
                res[e, R_CL] = oe[tk.O_METRICS + 0]
                res[e, R_OL] = oe[tk.O_METRICS + 1]
                res[e, R_PK] = oe[tk.O_METRICS + 3]
                res[e, R_EN] = oe[tk.O_METRICS + 5]
                if prune:
                    best = min(best, ct + s[C_OFFSET])
            dead[e] = d or done
            ex_prev[e] = ex
        # the bound of this step's finished candidates prunes the slower ones
        m = 0
        for a in range(n):
            e = ids[a]
            if not (dead[e] or X[e, K.X_BOOK + tk.B_T_CYCLE] + sched[e, C_OFFSET] > best + 1e-9):
                ids[m] = e
                m += 1
        n = m
    return 0


def _batch_of(state: S.State, B: int) -> S.State:
    """``state`` with batch B: a batch of one is repeated, a batch of B is copied."""
    n = int(np.shape(state.T_K)[0])
    if n not in (1, B):
        raise ValueError(f"rollout: start state batch {n} does not match {B} candidates")
    return S.State(*(np.repeat(np.asarray(a, dtype=float), B // n, axis=0) for a in state))


def rollout(task: tk.Task, state0: S.State, t_on_s, T_hold_K, level=0.0, t_level_s=0.0, *,
            T_close_K=np.nan, bound_s: float = math.inf, horizon_s: float = HORIZON_S, record: bool = False,
            prune: bool = True, offset_s=0.0, pre_start_s=np.nan, pre_s=0.0) -> Rollout:
    """Simulate one cycle from ``state0`` (batch of one, at a grip command) for every
    candidate schedule: ``I_max`` for ``t_on_s``, then ``level * I_max`` for ``t_level_s``,
    then the regulation at ``T_close_K`` until closed (nan = the hold's) and at ``T_hold_K``
    while holding (nan = no current), no current after release but the pre-heat: ``I_max``
    from ``pre_start_s`` after the release command for ``pre_s`` (nan: none; see the module
    docstring).
    Arguments broadcast to one value per candidate; ``state0`` is a batch of one or one
    start state per candidate. Pruning (``prune``, ``bound_s``) compares ``offset_s`` + the
    cycle time (per candidate: time already spent before this cycle, for the pre-heat's
    two-cycle objective). The candidates run in the compiled :func:`_rollout_kernel`: the
    env's own step and bookkeeping, so the env replays a plan exactly."""
    t_on, T_hold, lev, t_lev, T_close, pre0, pre_len, off = (np.array(v, dtype=float) for v in np.broadcast_arrays(
        np.atleast_1d(np.asarray(t_on_s, dtype=float)), T_hold_K, level, t_level_s, T_close_K, pre_start_s, pre_s,
        offset_s))
    pre0 = np.where(np.isfinite(pre0), pre0, math.inf)
    B = t_on.size
    sched = np.ascontiguousarray(np.stack([t_on, t_on + t_lev, lev, T_close, T_hold, pre0, pre0 + pre_len, off], axis=1))
    cfg = task.config
    dt = float(cfg.dt_s)
    model = task.model
    if np.shape(model.thermal.T_amb_K)[0] != 1:
        raise ValueError("rollout: the task's model must hold one parameter set")
    task1 = task._replace(config=dataclasses.replace(cfg, n_cycles=1))
    buf = K.new_buffers(B)
    K.put_envs(buf, np.arange(B), _batch_of(state0, B))
    max_steps = int(math.ceil(horizon_s / dt))
    rec = np.zeros((B, max_steps) if record else (0, 0))
    n_rec = np.zeros(B, dtype=np.int64)
    res = np.empty((B, len(R_FIELDS)))
    status = _rollout_kernel(K.pack_shared(task1, dt), K.pack_env(model.thermal, model.kinetics), buf.X, buf.XI,
                             sched, float(bound_s), max_steps, bool(prune), bool(record), rec, n_rec, res)
    if status != 0:
        raise ParameterError("current must be finite")
    r = {f: res[:, j] for j, f in enumerate(R_FIELDS)}
    end = S.State(*(np.where(np.isfinite(r["cycle_time_s"]).reshape((B,) + (1,) * (a.ndim - 1)), a, np.nan)
                    for a in K.views(buf)[0]))
    for f in ("hold_engaged", "hold_failed"):
        r[f] = r[f] > 0.5
    return Rollout(**r, feasible=np.isfinite(r["cycle_time_s"]),
                   currents_A=[rec[j, :n_rec[j]].copy() for j in range(B)] if record else None, end_state=end)


# ------------------------------------------------------------------ the plan
class Plan(NamedTuple):
    """The best schedule found for one cycle and what the env will measure with it."""

    t_on_s: float                  # full current from the grip command
    level: float                   # then this fraction of I_max ...
    t_level_s: float               # ... for this long
    T_close_C: float | None        # then regulate at this temperature until closed (None: no current)
    T_hold_C: float | None         # then hold at this temperature (None: no hold current)
    cycle_time_s: float            # the cycle-time lower bound (within the schedule family)
    close_latency_s: float
    open_latency_s: float
    peak_temperature_C: float
    energy_J: float
    currents_A: np.ndarray         # per control step from the grip command to the open crossing (0 after release but the pre-heat)
    feasible: bool
    evaluations: int
    pre_start_s: float = math.nan  # pre-heat (I_max) from this long after the release command ...
    pre_s: float = 0.0             # ... for this long (0: none)
    next_cycle_s: float = math.nan  # the next cycle's planned time from this plan's end state (pre-heat search)


INFEASIBLE = Plan(math.nan, 0.0, 0.0, None, None, math.inf, math.nan, math.nan, math.nan, math.nan, np.zeros(0), False, 0)


def hold_temperature_K(task: tk.Task) -> float:
    """Lowest constant wire temperature that keeps the finger at the hold threshold once the
    wire has cooled to it from the austenitic (closed) state: the cooling curve (Mf -> Ms)
    at the austenite fraction whose static equilibrium is the hold threshold."""
    model = task.model
    fm = model.finger
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        ex = float(S.fg.tendon_excursion(S.equilibrium_theta(mid, model), fm))
        lo, hi = (mid, hi) if ex < task.hold_m else (lo, mid)
    kin = task.preset.params.kinetics
    s = math.acos(1.0 - 2.0 * hi) / math.pi          # inverse of eq. 4.45's cosine
    return kin.Mf_K + s * (kin.Ms_K - kin.Mf_K)


def _key_of(r: Rollout, i: int) -> tuple[float, float]:
    return (float(r.cycle_time_s[i]), float(r.score_s[i]))


def plan_cycle(task: tk.Task, state0: S.State, *, horizon_s: float = HORIZON_S, seed: int = 0,
               t_on_margin_s: float = 0.0, next_plan=None) -> Plan:
    """Time-optimal schedule for one cycle from ``state0`` (at the grip command).

    ``next_plan``: when another cycle follows and the env lets current through while
    releasing, a function ``state -> Plan`` that plans the next cycle (without a pre-heat of
    its own) from its grip command; then the pre-heat at the end of this cycle's opening is
    searched (:func:`_search_preheat`) for the least time of this cycle and the next.

    ``t_on_margin_s`` > 0 lengthens the full-current pulse of the optimum found by that much
    (a demonstration for behaviour cloning that does not sit on the knife edge: a pulse
    1 ms shorter than the optimum can stall short of the closed threshold)."""
    from scipy.optimize import differential_evolution

    cfg = task.config
    dt = float(cfg.dt_s)
    kin = task.preset.params.kinetics
    lo_T, hi_T = float(np.min(task.model.thermal.T_amb_K)) + 1.0, task.T_max_K - 1.0
    # the fastest closing: full current, regulated 1 K under T_max (sets the t_on range, and
    # shows whether closing is possible at all)
    probe = rollout(task, state0, [0.0], [hi_T], T_close_K=[hi_T], horizon_s=horizon_s)
    evals = 1
    t_full = probe.first_close_s[0]
    if not np.isfinite(t_full):   # cannot close without overheating (or within the horizon)
        return INFEASIBLE._replace(evaluations=evals)
    T_star = hold_temperature_K(task)
    thermostat = np.linspace(min(kin.As_K, hi_T), hi_T, N_THERMOSTAT)
    Th_opts = np.concatenate([[np.nan], np.clip(T_star + np.array(HOLD_MARGINS_K), lo_T, hi_T)])

    # stage 1: (a) t_on grid, no regulation while closing; (b) regulated closing at a T_close
    # grid (full current until there); without hold current, and with the T_hold options too
    # if the wire gets that cold while gripping or a candidate drops the finger in the hold
    # (else they are the same schedules); then zoom on the winning family's parameter
    t_lo, t_hi = T_ON_RANGE[0] * t_full, t_full + T_ON_RANGE[1]
    t_grid = np.linspace(t_lo, t_hi, N_TON)

    def grid(hold_opts):
        ta, Ta = (a.ravel() for a in np.meshgrid(t_grid, hold_opts, indexing="ij"))
        cb, Tb = (a.ravel() for a in np.meshgrid(thermostat, hold_opts, indexing="ij"))
        return (np.concatenate([ta, np.zeros(cb.size)]), np.concatenate([Ta, Tb]),
                np.concatenate([np.full(ta.size, np.nan), cb]))

    tt, TT, CC = grid(np.array([np.nan]))
    r = rollout(task, state0, tt, TT, T_close_K=CC, horizon_s=horizon_s, prune=False)
    evals += tt.size
    if np.any(r.hold_failed | (r.feasible & (r.min_T_after_K <= np.nanmax(Th_opts)))):
        tt, TT, CC = grid(Th_opts)
        r = rollout(task, state0, tt, TT, T_close_K=CC, horizon_s=horizon_s)
        evals += tt.size
    if not np.any(r.feasible):
        return INFEASIBLE._replace(evaluations=evals)
    i = int(np.lexsort((r.score_s, r.cycle_time_s))[0])
    x_best = (tt[i], TT[i], 0.0, 0.0, CC[i])
    k_best, eng, marg = _key_of(r, i), r.hold_engaged[i], r.hold_margin_m[i]
    regulated = bool(np.isfinite(CC[i]))
    step = (thermostat[1] - thermostat[0]) if regulated else (t_grid[1] - t_grid[0])
    for _ in range(N_ZOOM):
        x_new = x_best[4 if regulated else 0] + np.linspace(-step, step, N_FINE)
        x_new = np.clip(x_new, lo_T, hi_T) if regulated else np.clip(x_new, dt / 100, None)
        opts = Th_opts if eng else np.array([x_best[1]])
        xx, TT = (a.ravel() for a in np.meshgrid(x_new, opts, indexing="ij"))
        tt, CC = (np.zeros(xx.size), xx) if regulated else (xx, np.full(xx.size, np.nan))
        r = rollout(task, state0, tt, TT, T_close_K=CC, bound_s=k_best[0], horizon_s=horizon_s)
        evals += tt.size
        if np.any(r.feasible):
            i = int(np.lexsort((r.score_s, r.cycle_time_s))[0])
            if _key_of(r, i) < k_best:
                x_best, k_best = (tt[i], TT[i], 0.0, 0.0, CC[i]), _key_of(r, i)
                eng, marg = r.hold_engaged[i], r.hold_margin_m[i]
        step *= 2.0 / (N_FINE - 1)
    if not regulated and x_best[0] > 0:
        # the knife edge: the cycle is fastest for the shortest pulse that still closes (the
        # closing creeps, the opening starts cooler); bisect the interval below the best
        # pulse (one zoom spacing) between the pulses that close and those that stall
        lo, hi = max(x_best[0] - step, dt / 100), x_best[0]
        for _ in range(N_EDGE):
            pts = np.linspace(lo, hi, N_EDGE_POINTS + 2)[1:-1]
            r = rollout(task, state0, pts, x_best[1], T_close_K=np.nan, horizon_s=min(horizon_s, k_best[0] + 2.0),
                        prune=False)
            evals += pts.size
            if not np.any(r.feasible):
                lo = pts[-1]
                continue
            i = int(np.lexsort((r.score_s, r.cycle_time_s))[0])
            if _key_of(r, i) < k_best:
                x_best, k_best = (pts[i], x_best[1], 0.0, 0.0, x_best[4]), _key_of(r, i)
                eng, marg = r.hold_engaged[i], r.hold_margin_m[i]
            j = int(np.argmax(r.feasible))            # the shortest pulse that closes
            lo, hi = (pts[j - 1] if j > 0 else lo), pts[j]

    # stage 2, when the hold constraint is what limits the cycle (the finger comes close to
    # the hold threshold, or the hold current is used):
    # differential evolution over (t_on, level, t_level, T_close, T_hold option), seeded
    # with the stage-1 optimum; T_close below As means "no regulation while closing"
    if eng or marg < HOLD_ACTIVE_FRACTION * (task.closed_m - task.hold_m):
        n_opt = len(Th_opts)
        Tc_lo = thermostat[0] - 10.0
        bounds = [(0.0, t_hi), (0.0, 1.0), (0.0, T_LEVEL_SPAN * t_full + cfg.t_hold_s), (Tc_lo, hi_T),
                  (0.0, n_opt - 1e-9)]
        Th_index = lambda v: np.clip(np.floor(v).astype(int), 0, n_opt - 1)  # noqa: E731
        Tc_of = lambda v: np.where(v < thermostat[0], np.nan, v)  # noqa: E731
        cache: dict[tuple, tuple[float, float]] = {}

        def objective(X):
            X = X.T if X.ndim > 1 else X.reshape(1, 5)     # scipy passes (5, S)
            rr = rollout(task, state0, X[:, 0], Th_opts[Th_index(X[:, 4])], X[:, 1], X[:, 2], T_close_K=Tc_of(X[:, 3]),
                         horizon_s=min(horizon_s, k_best[0] + 2.0), prune=False)
            for j in range(X.shape[0]):
                cache[tuple(X[j])] = _key_of(rr, j)
            return np.where(rr.feasible, rr.score_s, 1e3)

        rng = np.random.default_rng(seed)
        pop = rng.uniform([b[0] for b in bounds], [b[1] for b in bounds], size=(DE_POP, 5))
        i_opt = 0 if np.isnan(x_best[1]) else int(np.nanargmin(np.abs(Th_opts - x_best[1])))
        pop[0] = [min(x_best[0], t_hi), 0.0, 0.0, x_best[4] if regulated else Tc_lo, i_opt + 0.5]
        res = differential_evolution(objective, bounds, init=pop, maxiter=DE_GENERATIONS, seed=seed, polish=False,
                                     vectorized=True, updating="deferred", tol=0.0)
        evals += int(res.nfev)
        X = np.asarray(res.x, dtype=float)
        key = cache.get(tuple(X))
        if key is not None and key < k_best:
            x_best, k_best = (X[0], Th_opts[Th_index(X[4:5])[0]], X[1], X[2], float(Tc_of(X[3]))), key

    t_on, T_h, lev, t_lev, T_c = x_best
    t_on = t_on + t_on_margin_s if t_on > 0 else t_on
    final = rollout(task, state0, [t_on], [T_h], lev, t_lev, T_close_K=[T_c], horizon_s=horizon_s, record=True)
    evals += 1
    pre0, pre_len, next_s = math.nan, 0.0, math.nan
    if next_plan is not None and final.feasible[0]:
        pre0, pre_len, next_s, n_ev = _search_preheat(task, state0, (t_on, T_h, lev, t_lev, T_c), final, next_plan,
                                                      horizon_s)
        evals += n_ev
        if pre_len > 0:
            final = rollout(task, state0, [t_on], [T_h], lev, t_lev, T_close_K=[T_c], horizon_s=horizon_s, record=True,
                            pre_start_s=pre0, pre_s=pre_len)
            evals += 1
    used_hold = bool(final.hold_engaged[0])
    return Plan(t_on_s=float(t_on), level=float(lev), t_level_s=float(t_lev),
                T_close_C=float(T_c - KELVIN_OFFSET) if np.isfinite(T_c) else None,
                T_hold_C=float(T_h - KELVIN_OFFSET) if used_hold else None,
                cycle_time_s=float(final.cycle_time_s[0]), close_latency_s=float(final.close_latency_s[0]),
                open_latency_s=float(final.open_latency_s[0]), peak_temperature_C=float(final.peak_temperature_C[0]),
                energy_J=float(final.energy_J[0]), currents_A=final.currents_A[0], feasible=bool(final.feasible[0]),
                evaluations=evals, pre_start_s=float(pre0), pre_s=float(pre_len), next_cycle_s=float(next_s))


def _search_preheat(task: tk.Task, state0: S.State, x, base: Rollout, next_plan, horizon_s: float):
    """The pre-heat at the end of the opening: full current from ``lead`` before the open
    crossing of the schedule ``x`` (``base``: its rollout) for ``length``. The wire warms
    below As, where xi is frozen, while the finger's lag keeps it moving to the open
    threshold; the next cycle starts warmer. Objective: this cycle's time (the pre-heat may
    delay the crossing) plus the next cycle's planned time (``next_plan`` from the state at
    the crossing). Candidates: leads on :data:`PRE_LEADS_STEPS` with lengths of the whole
    lead and of half of it; per crossing delay in :data:`PRE_DELAYS_STEPS` steps, the one
    that puts the most heat in is planned through, and the leads of the best are then
    bisected at the delay boundary (:data:`N_PRE_EDGE` rounds). Returns
    (pre_start_s, pre_s, next cycle's time, evaluations); pre_s = 0 when no pre-heat beats
    none."""
    dt = float(task.config.dt_s)
    t_on, T_h, lev, t_lev, T_c = x
    ct0, L0 = float(base.cycle_time_s[0]), float(base.open_latency_s[0])
    ref = next_plan(S.State(*(a[:1] for a in base.end_state)))
    evals = ref.evaluations
    best = (ct0 + ref.cycle_time_s, math.nan, 0.0, ref.cycle_time_s)     # (total, start, length, next)
    if not ref.feasible:
        return best[1], best[2], best[3], evals

    def run(start, length):
        r = rollout(task, state0, np.full(start.size, t_on), T_h, lev, t_lev, T_close_K=T_c, pre_start_s=start,
                    pre_s=length, horizon_s=min(horizon_s, ct0 + 2.0), prune=False)
        return r, np.round((r.cycle_time_s - ct0) / dt)

    leads = np.array(PRE_LEADS_STEPS, dtype=float) * dt
    leads = leads[leads < L0 - dt]
    starts = np.concatenate([L0 - leads, L0 - leads])
    lens = np.concatenate([leads, 0.5 * leads])
    r, delay = run(starts, lens)
    evals += starts.size
    for dl in PRE_DELAYS_STEPS:
        sel = r.feasible & (delay == dl)
        if not np.any(sel):
            continue
        i = int(np.argmax(np.where(sel, r.energy_J, -np.inf)))
        # the longest lead of this delay that still heats more: bisect toward the next lead
        lo_lead, length_frac = L0 - starts[i], lens[i] / (L0 - starts[i])
        longer = leads[leads > lo_lead + 1e-12]
        hi_lead = float(longer[0]) if longer.size else lo_lead
        s_i, l_i, e_i = starts[i], lens[i], r.energy_J[i]
        for _ in range(N_PRE_EDGE if hi_lead > lo_lead else 0):
            lead = np.linspace(lo_lead, hi_lead, N_PRE_EDGE_POINTS + 2)[1:-1]
            rr, dd = run(L0 - lead, length_frac * lead)
            evals += lead.size
            good = rr.feasible & (dd == dl)
            if np.any(good):
                k = int(np.argmax(np.where(good, rr.energy_J, -np.inf)))
                if rr.energy_J[k] > e_i:
                    s_i, l_i, e_i = L0 - lead[k], length_frac * lead[k], rr.energy_J[k]
                    lo_lead = lead[k]
                bad = lead[(lead > lo_lead) & ~good]
                hi_lead = float(bad[0]) if bad.size else hi_lead
            else:
                hi_lead = float(lead[0])
        fin, _ = run(np.array([s_i]), np.array([l_i]))
        evals += 1
        if not fin.feasible[0]:
            continue
        nxt = next_plan(S.State(*(a[:1] for a in fin.end_state)))
        evals += nxt.evaluations
        total = float(fin.cycle_time_s[0]) + nxt.cycle_time_s
        if nxt.feasible and total < best[0] - 1e-9:
            best = (total, float(s_i), float(l_i), nxt.cycle_time_s)
    return best[1], best[2], best[3], evals


# ------------------------------------------------------------------ the controller
def _state_from_obs(o: np.ndarray, task: tk.Task) -> S.State:
    th = o[2:5].astype(float)
    q = S.fg.q_from_theta(th)
    qd = S.fg.q_from_theta(o[10:13].astype(float))
    return S.State(T_K=np.array([o[OBS_T_C] + KELVIN_OFFSET]), xi=np.array([float(o[OBS_XI])]),
                   q=q.reshape(1, 3), qd=qd.reshape(1, 3), theta_v=th.reshape(1, 3))


def _key(task: tk.Task, state: S.State):
    # what a one-cycle plan depends on: parameters, task config up to the episode-level
    # settings (cycle count, time limit, reward, randomization ranges), limits, start state
    cfg = dataclasses.replace(task.config, n_cycles=1, max_episode_s=1.0, reward=tk.RewardWeights(),
                              randomization=tk.Randomization())
    return (task.preset.params, cfg, task.T_max_K, tuple(np.concatenate([np.ravel(a) for a in state]).tolist()))


class OptimalController(Controller):
    """Replays the time-optimal plan of every cycle (see the module docstring).

    ``plans`` lists every cycle's :class:`Plan` in the order they were made (cache hits
    included), ``plan_log`` the same as (sub-env index, plan); ``last_plan`` is the latest.
    """

    name = "optimal"
    _CACHE: dict[Any, Plan] = {}
    _CACHE_MAX = 512
    # optional cache shared by several processes, consulted after the local one:
    # ``get(key) -> Plan | None`` and ``put(key, plan)`` (sma_grip_env.distributed's Ray store)
    plan_store: Any = None

    def __init__(self, horizon_s: float = HORIZON_S, t_on_margin_s: float = 0.0, preheat: bool = False) -> None:
        super().__init__()
        self.horizon_s = float(horizon_s)
        self.t_on_margin_s = float(t_on_margin_s)
        self.preheat = bool(preheat)
        self.plans: list[Plan] = []
        self.last_plan: Plan | None = None

    def settings(self) -> dict[str, Any]:
        return {"horizon_s": self.horizon_s, "t_on_margin_s": self.t_on_margin_s, "preheat": self.preheat}

    def _on_reset(self) -> None:
        if self.task.config.action_repeat != 1:
            raise ValueError(f"optimal: plans one current per physics step; evaluate it with action_repeat=1 "
                             f"(got {self.task.config.action_repeat}): its bound is a lower bound for every "
                             f"action_repeat (their schedules are among its candidates)")
        self._sched: list[np.ndarray | None] = [None] * self.n_envs
        self._step = np.zeros(self.n_envs, dtype=np.int64)
        self.plans = []
        self.plan_log: list[tuple[int, Plan]] = []

    def plan_for(self, i: int, obs_row: np.ndarray) -> Plan:
        task = self.handle.task_for(i)
        state = self.handle.state_for(i) if self.handle.has_state else None
        if state is None:
            state = _state_from_obs(obs_row, task)
        cycle = self.handle.cycle_for(i)
        # the pre-heat needs a next cycle in this episode and current while releasing
        # (not with release_interlock; not with a bare task, whose cycle count is unknown)
        preheat = self.preheat and not task.config.release_interlock and cycle is not None \
            and cycle + 1 < task.config.n_cycles
        return self._plan(task, state, preheat)

    def _plan(self, task: tk.Task, state: S.State, preheat: bool) -> Plan:
        key = (_key(task, state), self.horizon_s, self.t_on_margin_s, preheat)
        plan = self._CACHE.get(key)
        if plan is None and self.plan_store is not None:
            plan = self.plan_store.get(key)
        if plan is None:
            nxt = (lambda st: self._plan(task, st, False)) if preheat else None
            plan = plan_cycle(task, state, horizon_s=self.horizon_s, t_on_margin_s=self.t_on_margin_s, next_plan=nxt)
            if self.plan_store is not None:
                self.plan_store.put(key, plan)
            if len(self._CACHE) >= self._CACHE_MAX:
                self._CACHE.clear()
            self._CACHE[key] = plan
        return plan

    def n_plans(self) -> int:
        return len(self.plan_log)

    def plans_since(self, k: int) -> list[tuple[int, Plan]]:
        return self.plan_log[k:]

    def _current(self, obs, phase, start):
        out = np.zeros(self.n_envs)
        for i in np.nonzero(start)[0]:
            plan = self.plan_for(int(i), obs[i])
            self.plans.append(plan)
            self.plan_log.append((int(i), plan))
            self.last_plan = plan
            self._sched[i] = plan.currents_A if plan.feasible else None
            self._step[i] = 0
        for i in range(self.n_envs):
            sched = self._sched[i]
            if phase[i] == OPENING and sched is None:
                continue
            k = self._step[i]
            if sched is not None and k < sched.size:
                out[i] = sched[k]
            elif sched is None:
                # no feasible plan (cannot close below T_max): heat up to 5 K under T_max
                out[i] = self.I_max if obs[i, OBS_T_C] + KELVIN_OFFSET < self.handle.task_for(i).T_max_K - 5.0 else 0.0
        self._step += 1
        return out
