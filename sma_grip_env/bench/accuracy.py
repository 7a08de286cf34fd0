"""Accuracy benchmark: error against the reference mode, and cost, per scene x integrator x dt.

For every preset (``thesis``, ``default``), standard current profile (:func:`standard_profiles`),
method (a :class:`Method`: a scene with its integrator and sub-step cap, :func:`methods`)
and control step dt, the fixed-step simulator is run from the preset's initial state and
compared with the reference mode of the *full* model (scipy ``solve_ivp``, LSODA,
rtol 1e-11, atol 1e-11, switching exactly at the profile's switch times; computed once per
preset and profile and reused by every method and dt):

* state errors, at the method's own output times t_k = k dt: max |dT| (K), max |dtheta|
  over the three joints (deg), max |dF| of the tendon force (N);
* task-metric errors of one grip cycle (:func:`grip_cycle`, thresholds of the env task of
  the preset): close latency, open latency, cycle time (s, and relative);
* cost: wall time per simulated second and control steps per wall second of the compiled
  step kernel (:func:`run_kernel`: the kernel of :func:`sma_grip_env.system.step` driven
  from compiled code, so Python overhead of the env wrapper is not counted; that overhead
  is the same for every method and is measured by ``bench speed``).

Every switch time of the standard profiles lies on the 50 ms grid, so every control dt of
the benchmark (1, 5, 10, 20, 50 ms) samples the current exactly: the errors are those of
the integration (sub-stepping, splitting, the integrator, the scene's simplifications),
not of the input sampling.

Run ``python -m sma_grip_env.bench.accuracy [--quick] [--out runs/bench]``: writes
``accuracy.csv`` (one row per preset x profile x method x dt), ``accuracy_summary.csv``
(aggregated over the profiles: max error, total cost), ``work_precision.png`` and
``pareto_dt20ms.png`` (the methods at the env's dt) and ``accuracy.md`` (the tables of
docs/benchmarks.md). ``--replot`` redraws the two plots from an earlier ``accuracy_summary.csv``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from ..cli import _Parser
from ..outputs import Outputs
from .. import system as S
from ..envs.task import TaskConfig, compile_task
from ..integrators import METHODS
from ..params import Preset, load_preset
from ..physics._jit import njit
from ..reference import simulate_reference
from ..simulate import CurrentProfile

PRESETS = ("thesis", "default")
DTS_S = (1e-3, 5e-3, 10e-3, 20e-3, 50e-3)
QUICK_DTS_S = (1e-3, 20e-3, 50e-3)
REF_DT_S = 1e-3          # reference output grid (every dt of the benchmark is a multiple)
REF_RTOL, REF_ATOL = 1e-11, 1e-11   # rtol tighter than the reference mode's default (1e-9): see docs
REF_RTOL_SHIFTED = 1e-10            # with the stress shift (its relaxed kinetics), see reference_run
# (atol 1e-13 made LSODA stall on the default preset where the cooling curve meets a partial
# austenite fraction mid-band: the apparent heat capacity jumps there, see docs/benchmarks.md)

# the environment's defaults (TaskConfig: scene "full", dt 20 ms; Scene "full": ros2, h <= 5 ms)
DEFAULT_METHOD = "full"
DEFAULT_DT_S = 0.02

# targets for the default method at the env's dt (issue: "fast and accurate")
TARGETS = {"cycle_rel": 0.01, "cycle_abs_s": 0.010, "theta_deg": 0.5, "T_K": 0.05}


# ------------------------------------------------------------------ profiles
@dataclass(frozen=True)
class BenchProfile:
    """A current profile with the simulated duration and a one-line description."""

    name: str
    profile: CurrentProfile
    duration_s: float
    description: str

    @property
    def t_on_s(self) -> float:
        """First switch-on: the start of the first segment with current > 0."""
        for t, i in zip(self.profile.times_s, self.profile.currents_A):
            if i > 0:
                return float(t)
        return math.nan

    @property
    def t_off_s(self) -> float:
        """The current's last switch-off: start of the trailing zero-current segment."""
        ts, cs = self.profile.times_s, self.profile.currents_A
        if cs[-1] != 0.0 or all(c == 0.0 for c in cs):
            return math.nan
        k = len(cs) - 1
        while k > 0 and cs[k - 1] == 0.0:
            k -= 1
        return float(ts[k])


def pwm_profile(current_A: float = 3.0, period_s: float = 0.2, duty: float = 0.5, active_s: float = 6.0
                ) -> CurrentProfile:
    """A PWM train: ``current_A`` for ``duty * period_s`` of every period, for ``active_s``, then off."""
    n = int(round(active_s / period_s))
    times, cur = [], []
    for k in range(n):
        times += [round(k * period_s, 9), round(k * period_s + duty * period_s, 9)]
        cur += [current_A, 0.0]
    return CurrentProfile(tuple(times), tuple(cur))


def random_profile(seed: int = 0, active_s: float = 8.0, grid_s: float = 0.1, i_lo: float = 1.0,
                   i_hi: float = 3.0, p_zero: float = 0.2) -> CurrentProfile:
    """Seeded random piecewise-constant current: segments of 1-10 grid steps, current uniform in
    [i_lo, i_hi] (zero with probability p_zero, never in the first or last segment), for
    ``active_s``, then off. Switch times lie on the ``grid_s`` grid."""
    rng = np.random.default_rng(seed)
    times, cur = [], []
    k, n_total = 0, int(round(active_s / grid_s))
    while k < n_total:
        n = min(int(rng.integers(1, 11)), n_total - k)
        i = float(np.round(rng.uniform(i_lo, i_hi), 3))
        if k > 0 and k + n < n_total and rng.random() < p_zero:
            i = 0.0
        times.append(round(k * grid_s, 9))
        cur.append(i)
        k += n
    times.append(round(n_total * grid_s, 9))
    cur.append(0.0)
    # merge equal neighbours (CurrentProfile does not require it, but the switch count is cleaner)
    t2, c2 = [times[0]], [cur[0]]
    for t, c in zip(times[1:], cur[1:]):
        if c != c2[-1]:
            t2.append(t)
            c2.append(c)
    return CurrentProfile(tuple(t2), tuple(c2))


def standard_profiles(seed: int = 0) -> dict[str, BenchProfile]:
    """The four standard profiles of the benchmark (all switch times on the 50 ms grid).

    The durations leave every profile time to complete a grip cycle on both presets: on the
    calibrated ``default`` (c 462 J/kgK, convection x 0.567, hysteretic flexures) the wire
    cools slowly and the flexures creep back, so the open threshold is crossed 22 s (1.7 A x 3 s)
    to 42 s (2 A x 8 s) after the switch-on (reference); the thesis finger opens by 15 s."""
    return {p.name: p for p in (
        BenchProfile("thesis_2A_8s", CurrentProfile.pulse(2.0, 8.0), 60.0,
                     "thesis section 4.3.1: 2 A for 8 s, then cooling"),
        BenchProfile("experiment_1.7A_3s", CurrentProfile.pulse(1.7, 3.0), 35.0,
                     "thesis chapter 5 experiment: 1.7 A for 3 s, then cooling"),
        BenchProfile("pwm_3A_5Hz", pwm_profile(3.0, 0.2, 0.5, 6.0), 60.0,
                     "PWM: 3 A, 100 ms on / 100 ms off for 6 s, then cooling"),
        BenchProfile(f"random_seed{seed}", random_profile(seed), 60.0,
                     f"seeded random piecewise-constant (seed {seed}): 0.1-1 s segments of 1-3 A "
                     "(20 % zero) for 8 s, then cooling"),
    )}


# ------------------------------------------------------------------ methods (what is compared)
@dataclass(frozen=True)
class Method:
    """A scene to run (integrator and sub-step cap included) and what it drops vs ``full``."""

    label: str
    scene: S.Scene
    kind: str           # "integrator" (full physics, other method/h), "scene" (built-in), "ablation"
    drops: str = ""

    def applies_to(self, preset: Preset) -> bool:
        """False when the ablation removes something the preset does not have (a no-op run)."""
        p = preset.params
        sc = self.scene
        if not sc.latent_heat and p.thermal.latent_heat_J_kg == 0:
            return False
        if not sc.flexure_relaxation and p.finger.relax_stiffness_ratio == 0:
            return False
        if not sc.gravity and p.finger.g_m_s2 == 0:
            return False
        return True


def _full(label: str, **kw) -> S.Scene:
    return dataclasses.replace(S.SCENES["full"], name=label, **kw)


def methods(quick: bool = False) -> list[Method]:
    """Methods of the benchmark. The explicit ones get sub-steps below their stability limit
    (RK4 1.47 / 1.38 ms, Euler 1.06 / 0.81 ms on thesis / default: see ``bench stability``)."""
    ms = [
        Method("full", S.SCENES["full"], "scene", "nothing (env default: ROS2, h <= 5 ms)"),
        Method("full/ros2/h1ms", _full("full/ros2/h1ms", substep_s=1e-3), "integrator"),
        Method("full/ros2/h2.5ms", _full("full/ros2/h2.5ms", substep_s=2.5e-3), "integrator"),
        Method("full/ros2/h10ms", _full("full/ros2/h10ms", substep_s=10e-3), "integrator"),
        Method("full/ros2/h20ms", _full("full/ros2/h20ms", substep_s=20e-3), "integrator"),
        Method("full/implicit_euler/h5ms", _full("full/implicit_euler/h5ms", integrator="implicit_euler"),
               "integrator"),
        Method("full/implicit_euler/h1ms", _full("full/implicit_euler/h1ms", integrator="implicit_euler",
                                                 substep_s=1e-3), "integrator"),
        Method("full/rk4/h1ms", _full("full/rk4/h1ms", integrator="rk4", substep_s=1e-3), "integrator"),
        Method("full/rk4/h0.25ms", _full("full/rk4/h0.25ms", integrator="rk4", substep_s=0.25e-3), "integrator"),
        Method("full/euler/h0.5ms", _full("full/euler/h0.5ms", integrator="euler", substep_s=0.5e-3), "integrator"),
        Method("full/euler/h0.1ms", _full("full/euler/h0.1ms", integrator="euler", substep_s=0.1e-3), "integrator"),
        Method("fast", S.SCENES["fast"], "scene", "Coriolis/centripetal terms; h <= 10 ms"),
        Method("quasistatic", S.SCENES["quasistatic"], "scene",
               "finger inertia and damping (static equilibrium each control step); h <= 10 ms (thermal)"),
        Method("no_coriolis", _full("no_coriolis", coriolis=False), "ablation", "Coriolis/centripetal terms"),
        Method("no_gravity", _full("no_gravity", gravity=False), "ablation", "gravity on the links"),
        Method("no_latent_heat", _full("no_latent_heat", latent_heat=False), "ablation", "latent heat"),
        Method("no_relaxation", _full("no_relaxation", flexure_relaxation=False), "ablation",
               "viscoelastic (SLS) flexure relaxation"),
        Method("quasistatic/h5ms", dataclasses.replace(S.SCENES["quasistatic"], name="quasistatic/h5ms",
                                                       substep_s=5e-3), "ablation",
               "finger inertia and damping, at the full scene's h <= 5 ms"),
    ]
    if quick:
        keep = {"full", "full/ros2/h10ms", "full/implicit_euler/h5ms", "full/rk4/h1ms", "fast", "quasistatic",
                "no_gravity", "no_latent_heat"}
        ms = [m for m in ms if m.label in keep]
    return ms


# ------------------------------------------------------------------ running
@njit
def _drive(T, xi, Y, currents, dt, n_sub, th, kin, fm, fo, dynamic, method, coriolis, relax, linear):
    """Run the step kernel of :mod:`sma_grip_env.system` for one env through ``currents``
    (one value per control step); returns the states at t = 0, dt, ..., n dt and the Joule
    energy of every step."""
    n = currents.shape[0]
    ny = Y.shape[1]
    oT = np.empty(n + 1)
    ox = np.empty(n + 1)
    oY = np.empty((n + 1, ny))
    oJ = np.empty(n)
    oT[0] = T[0]
    ox[0] = xi[0]
    oY[0] = Y[0]
    cur = np.empty(1)
    joule = np.empty(1)
    conv = np.empty(1)
    for k in range(n):
        cur[0] = currents[k]
        S._step_kernel(T, xi, Y, cur, dt, n_sub, th, kin, fm, fo, dynamic, method, coriolis, relax, linear, joule,
                       conv)
        oT[k + 1] = T[0]
        ox[k + 1] = xi[0]
        oY[k + 1] = Y[0]
        oJ[k] = joule[0]
    return oT, ox, oY, oJ


@dataclass
class Trajectory:
    """Sampled trajectory (one env): times, T, xi, joint angles theta (n, 3), tendon
    excursion and force; ``joule_J`` per step (fixed-step runs only)."""

    t_s: np.ndarray
    T_K: np.ndarray
    xi: np.ndarray
    theta_rad: np.ndarray
    excursion_m: np.ndarray
    force_N: np.ndarray
    joule_J: np.ndarray | None = None

    @property
    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.T_K)) and np.all(np.isfinite(self.theta_rad)))


def _trajectory(t, T, xi, q, model: S.Model, joule=None) -> Trajectory:
    theta = S.fg.theta_from_q(q)
    with np.errstate(all="ignore"):
        ex = S.fg.tendon_excursion(theta, model.finger)
        F, _ = S.tendon(ex, xi, model)
    return Trajectory(t_s=t, T_K=T, xi=xi, theta_rad=theta, excursion_m=ex, force_N=F, joule_J=joule)


def step_currents(profile: CurrentProfile, dt_s: float, duration_s: float) -> np.ndarray:
    """Current of every control step: the profile's value at t_k = k dt (as ``simulate`` does)."""
    n = int(math.floor(duration_s / dt_s + 1e-9))
    return np.ascontiguousarray(profile.at(np.arange(n) * dt_s), dtype=float)


def run_kernel(model: S.Model, currents: np.ndarray, dt_s: float, state: S.State | None = None):
    """Drive the step kernel through ``currents`` from ``state`` (default: the initial state).

    Returns (T (n+1,), xi (n+1,), Y (n+1, ny), joule (n,)), Y = (q, q', [theta_v]).
    Identical to calling :func:`sma_grip_env.system.step` once per current, without the
    per-call Python overhead.
    """
    state = S.initial_state(model) if state is None else state
    sc = model.scene
    T0 = np.array([float(state.T_K)])
    xi0 = np.array([float(state.xi)])
    Y0 = S._pack(state, model, 1)
    return _drive(T0, xi0, Y0, np.ascontiguousarray(currents, dtype=float), float(dt_s),
                  S.n_substeps(dt_s, model), model.thermal, model.kinetics, model.finger, model.force,
                  sc.finger_dynamics, METHODS[sc.integrator], sc.coriolis, model.relax, model.linear_thermal)


def fixed_step_run(model: S.Model, bp: BenchProfile, dt_s: float, min_time_s: float = 0.05,
                   max_repeats: int = 5) -> tuple[Trajectory, float]:
    """Fixed-step trajectory and its wall time (the minimum over repeats, which are made
    until ``min_time_s`` of timing has accumulated, at most ``max_repeats``)."""
    cur = step_currents(bp.profile, dt_s, bp.duration_s)
    best, total, reps = math.inf, 0.0, 0
    out = None
    while reps < max_repeats and (reps == 0 or total < min_time_s):
        t0 = time.perf_counter()
        out = run_kernel(model, cur, dt_s)
        el = time.perf_counter() - t0
        best, total, reps = min(best, el), total + el, reps + 1
    T, xi, Y, J = out
    t = np.arange(T.shape[0]) * dt_s
    return _trajectory(t, T, xi, Y[:, 0:3], model, J), best


def time_runs(jobs: Sequence[tuple[S.Model, np.ndarray, float]], rounds: int = 5, min_time_s: float = 0.01,
              max_inner: int = 20) -> list[float]:
    """Wall time of each (model, currents, dt) kernel run: the minimum over ``rounds`` rounds that
    visit every job in turn (so that a load change on a shared machine hits all jobs alike, not
    one method), each round repeating a job until ``min_time_s`` has passed."""
    best = [math.inf] * len(jobs)
    for _ in range(rounds):
        for j, (model, cur, dt) in enumerate(jobs):
            total, reps = 0.0, 0
            while reps < max_inner and (reps == 0 or total < min_time_s):
                t0 = time.perf_counter()
                run_kernel(model, cur, dt)
                el = time.perf_counter() - t0
                best[j] = min(best[j], el)
                total, reps = total + el, reps + 1
    return best


def cost_repeats(jobs: dict[str, Sequence[tuple[S.Model, np.ndarray, float]]], rounds: int = 15,
                 seed: int = 0) -> dict[str, np.ndarray]:
    """Repeated, paired cost measurement (timeit-style) of whole methods.

    ``jobs[label]`` is a list of (model, currents, dt) kernel runs (one per profile). Every round
    times every method once on all of its runs (each run once: the runs are 10-100 ms, far above
    the timer resolution), visiting the methods in a new random order, so a change of load on a
    shared machine hits all methods of a round alike. Returns ``{label: array (rounds,)}`` of the
    total wall time of the method in each round; best-of-N is ``min``, the spread the distribution
    over the rounds, and ``a[k] / b[k]`` the paired cost ratio of two methods in round k.
    """
    rng = np.random.default_rng(seed)
    labels = list(jobs)
    out = {lab: np.empty(rounds) for lab in labels}
    for r in range(rounds):
        for j in rng.permutation(len(labels)):
            lab = labels[j]
            t = 0.0
            for model, cur, dt in jobs[lab]:
                t0 = time.perf_counter()
                run_kernel(model, cur, dt)
                t += time.perf_counter() - t0
            out[lab][r] = t
    return out


def reference_run(preset: Preset, bp: BenchProfile, dt_eval_s: float = REF_DT_S, rtol: float = REF_RTOL,
                  atol: float = REF_ATOL) -> Trajectory:
    """The reference mode of the full model (solve_ivp LSODA) sampled every ``dt_eval_s``."""
    model = S.build_model(preset.params, "full")
    n = int(math.floor(bp.duration_s / dt_eval_s + 1e-9))
    times = np.arange(n + 1) * dt_eval_s
    if np.any(model.kinetics.dTM_dF > 0) or np.any(model.kinetics.dTA_dF > 0):
        # the stress-shifted reference relaxes xi with tau = 10 us (reference.py): at rtol 1e-11
        # LSODA returns a non-finite state on the 2 A x 8 s profile; 1e-10 is the tightest that holds
        rtol = max(rtol, REF_RTOL_SHIFTED)
    states = simulate_reference(S.initial_state(model), bp.profile.segments(times[-1]), times, model,
                                rtol=rtol, atol=atol)
    T = np.array([float(s.T_K) for s in states])
    xi = np.array([float(s.xi) for s in states])
    q = np.array([np.asarray(s.q, dtype=float) for s in states])
    return _trajectory(times, T, xi, q, model)


# ------------------------------------------------------------------ metrics
def _crossing(t, x, level, start, upward) -> float:
    """First time at or after index ``start`` where x crosses ``level`` (x >= level if upward,
    else x <= level), linearly interpolated between samples; nan if never."""
    xs = x[start:]
    hit = xs >= level if upward else xs <= level
    if not np.any(hit):
        return math.nan
    k = int(np.argmax(hit)) + start
    if k == start or k == 0:
        return float(t[k])
    x0, x1 = x[k - 1], x[k]
    frac = (level - x0) / (x1 - x0) if x1 != x0 else 1.0
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def grip_cycle(traj: Trajectory, bp: BenchProfile, closed_m: float, open_m: float) -> dict[str, float]:
    """Grip-cycle measurement on a trajectory (thresholds on the tendon excursion, as the env task):

    * close latency: first time the excursion reaches ``closed_m`` (>=), from the first
      switch-on t_on;
    * open latency: from the current's last switch-off t_off, the first time at or after
      t_off that the excursion is at or below ``open_m`` — only if the finger had closed;
    * cycle time: (t_off + open latency) - t_on.

    Crossing times are interpolated linearly between samples (the env itself notices a
    crossing at the end of the control step, which adds up to one dt; that is a property of
    the env's sampling, not of the simulator, and is not counted here). nan where a
    threshold is never crossed.
    """
    t, ex = traj.t_s, traj.excursion_m
    t_on, t_off = bp.t_on_s, bp.t_off_s
    out = {"close_latency_s": math.nan, "open_latency_s": math.nan, "cycle_time_s": math.nan}
    if not (math.isfinite(t_on) and math.isfinite(t_off)):
        return out
    i_on = int(np.searchsorted(t, t_on - 1e-12))
    t_close = _crossing(t, ex, closed_m, i_on, True)
    if not math.isfinite(t_close):
        return out
    out["close_latency_s"] = t_close - t_on
    i_off = int(np.searchsorted(t, t_off - 1e-12))
    t_open = _crossing(t, ex, open_m, max(i_off, int(np.searchsorted(t, t_close))), False)
    if math.isfinite(t_open):
        out["open_latency_s"] = t_open - t_off
        out["cycle_time_s"] = t_open - t_on
    return out


def state_errors(traj: Trajectory, ref: Trajectory) -> dict[str, float]:
    """Max |dT| (K), max |dtheta| (deg, over the joints), max |dF| (N) at the samples of
    ``traj`` (each must be a time of the reference grid)."""
    idx = np.rint(traj.t_s / (ref.t_s[1] - ref.t_s[0])).astype(int)
    if idx[-1] >= ref.t_s.shape[0] or np.max(np.abs(ref.t_s[idx] - traj.t_s)) > 1e-9:
        raise ValueError("trajectory times are not on the reference grid")
    if not traj.finite:
        return {"err_T_K": math.inf, "err_theta_deg": math.inf, "err_F_N": math.inf}
    return {"err_T_K": float(np.max(np.abs(traj.T_K - ref.T_K[idx]))),
            "err_theta_deg": float(np.degrees(np.max(np.abs(traj.theta_rad - ref.theta_rad[idx])))),
            "err_F_N": float(np.max(np.abs(traj.force_N - ref.force_N[idx])))}


def thresholds(preset: Preset) -> tuple[float, float]:
    """(closed_m, open_m) of the env task of the preset (default TaskConfig, scene full)."""
    task = compile_task(TaskConfig(), preset=preset)
    return task.closed_m, task.open_m


# ------------------------------------------------------------------ the benchmark
@dataclass
class Row:
    preset: str
    profile: str
    method: str
    kind: str
    scene: str
    integrator: str
    substep_ms: float
    dt_ms: float
    h_ms: float
    sim_s: float
    n_steps: int
    wall_s: float
    stable: bool
    errors: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    ref_metrics: dict = field(default_factory=dict)

    @property
    def wall_per_sim_s(self) -> float:
        return self.wall_s / self.sim_s

    @property
    def steps_per_s(self) -> float:
        return self.n_steps / self.wall_s if self.wall_s > 0 else math.inf

    def metric_error(self, key: str) -> float:
        a, b = self.metrics.get(key, math.nan), self.ref_metrics.get(key, math.nan)
        if not self.stable:
            return math.inf
        if math.isnan(b):
            return math.nan
        if math.isnan(a):
            return math.inf        # the reference crosses, the method does not
        return abs(a - b)

    def flat(self) -> dict:
        d = {"preset": self.preset, "profile": self.profile, "method": self.method, "kind": self.kind,
             "scene_integrator": self.integrator, "substep_ms": self.substep_ms, "dt_ms": self.dt_ms,
             "h_ms": self.h_ms, "sim_s": self.sim_s, "n_steps": self.n_steps, "wall_s": self.wall_s,
             "wall_per_sim_s": self.wall_per_sim_s, "steps_per_s": self.steps_per_s,
             "substeps_per_sim_s": 1e3 / self.h_ms, "stable": int(self.stable)}
        d.update(self.errors)
        for k in ("close_latency_s", "open_latency_s", "cycle_time_s"):
            d[f"ref_{k}"] = self.ref_metrics.get(k, math.nan)
            d[k] = self.metrics.get(k, math.nan)
            d[f"err_{k}"] = self.metric_error(k)
        ref_cycle = self.ref_metrics.get("cycle_time_s", math.nan)
        d["err_cycle_rel"] = d["err_cycle_time_s"] / ref_cycle if ref_cycle and math.isfinite(ref_cycle) else math.nan
        return d


def _h_ms(dt_s: float, scene: S.Scene) -> float:
    n = max(1, math.ceil(dt_s / scene.substep_s - 1e-9))
    return dt_s / n * 1e3


def run(presets: Sequence[str | Preset] = PRESETS, quick: bool = False, dts_s: Sequence[float] | None = None,
        seed: int = 0, profiles: Sequence[str] | None = None, method_labels: Sequence[str] | None = None,
        log: Callable[[str], None] | None = print, timing_rounds: int | None = None,
        cost_rounds: int | None = None) -> tuple[list[Row], dict]:
    """Run the benchmark; returns (rows, references) with references[(preset, profile)] the
    reference Trajectory (computed once per preset and profile) and references[("cost", preset)]
    the repeated cost measurement at the env's dt (:func:`cost_repeats`, ``cost_rounds`` rounds,
    every method on all profiles; 0 skips it). Wall times of the rows: the minimum over
    ``timing_rounds`` interleaved rounds (:func:`time_runs`)."""
    timing_rounds = timing_rounds or (2 if quick else 3)
    cost_rounds = (3 if quick else 15) if cost_rounds is None else cost_rounds
    log = log or (lambda s: None)
    dts_s = tuple(dts_s or (QUICK_DTS_S if quick else DTS_S))
    if any(abs(dt / REF_DT_S - round(dt / REF_DT_S)) > 1e-9 for dt in dts_s):
        raise ValueError(f"every dt must be a multiple of the reference grid {REF_DT_S} s")
    profs = standard_profiles(seed)
    if profiles is not None:
        profs = {k: profs[k] for k in profiles}
    elif quick:
        profs = {k: v for k, v in profs.items() if k in ("experiment_1.7A_3s", f"random_seed{seed}")}
    ms = methods(quick)
    if method_labels is not None:
        ms = [m for m in ms if m.label in method_labels]
    rows: list[Row] = []
    refs: dict = {}
    for pre in presets:
        pre = load_preset(pre)
        closed_m, open_m = thresholds(pre)
        models = {m.label: S.build_model(pre.params, m.scene) for m in ms if m.applies_to(pre)}
        for mdl in models.values():   # compile / warm up outside the timing
            run_kernel(mdl, np.full(3, 1.0), 0.01)
        for bp in profs.values():
            t0 = time.perf_counter()
            ref = reference_run(pre, bp)
            refs[(pre.name, bp.name)] = ref
            ref_m = grip_cycle(ref, bp, closed_m, open_m)
            log(f"[{pre.name}] reference {bp.name}: {time.perf_counter() - t0:.1f} s; "
                + ", ".join(f"{k} {v:.3f}" for k, v in ref_m.items()))
            jobs = [(m, dt) for m in ms if m.label in models for dt in dts_s]
            trajs = [fixed_step_run(models[m.label], bp, dt, min_time_s=0.0, max_repeats=1)[0] for m, dt in jobs]
            walls = time_runs([(models[m.label], step_currents(bp.profile, dt, bp.duration_s), dt) for m, dt in jobs],
                              rounds=timing_rounds)
            for (m, dt), traj, wall in zip(jobs, trajs, walls):
                stable = traj.finite and bool(np.max(np.abs(traj.theta_rad)) < 2 * math.pi)
                rows.append(Row(preset=pre.name, profile=bp.name, method=m.label, kind=m.kind,
                                scene=m.scene.name,
                                integrator=m.scene.integrator if m.scene.finger_dynamics else "static",
                                substep_ms=m.scene.substep_s * 1e3, dt_ms=dt * 1e3, h_ms=_h_ms(dt, m.scene),
                                sim_s=float(traj.t_s[-1]), n_steps=traj.t_s.shape[0] - 1, wall_s=wall,
                                stable=stable, errors=state_errors(traj, ref),
                                metrics=grip_cycle(traj, bp, closed_m, open_m) if stable else {},
                                ref_metrics=ref_m))
            log(f"[{pre.name}] {bp.name}: {len(models) * len(dts_s)} fixed-step runs done")
        if cost_rounds and any(abs(dt - DEFAULT_DT_S) < 1e-12 for dt in dts_s):
            t0 = time.perf_counter()
            jobs = {lab: [(mdl, step_currents(bp.profile, DEFAULT_DT_S, bp.duration_s), DEFAULT_DT_S)
                          for bp in profs.values()] for lab, mdl in models.items()}
            sim_s = sum(math.floor(bp.duration_s / DEFAULT_DT_S + 1e-9) * DEFAULT_DT_S for bp in profs.values())
            refs[("cost", pre.name)] = {lab: w / sim_s for lab, w in cost_repeats(jobs, cost_rounds).items()}
            log(f"[{pre.name}] cost at dt {DEFAULT_DT_S * 1e3:g} ms: {cost_rounds} paired rounds of "
                f"{len(jobs)} methods in {time.perf_counter() - t0:.0f} s")
    return rows, refs


def cost_duel(preset: str | Preset, a: str = "no_coriolis", b: str = DEFAULT_METHOD, dt_s: float = DEFAULT_DT_S,
              rounds: int = 41, seed: int = 0, n_boot: int = 2000) -> dict:
    """Paired timing of two methods on all standard profiles (:func:`cost_repeats` with only
    these two, so each round is short and both see the same load): best-of-N and median cost
    of each, the per-round ratio a/b (median, 10/90 % percentiles, share of rounds a was
    cheaper) and a bootstrap 95 % interval of the median ratio."""
    pre = load_preset(preset)
    ms = {m.label: m for m in methods()}
    models = {lab: S.build_model(pre.params, ms[lab].scene) for lab in (a, b)}
    for mdl in models.values():
        run_kernel(mdl, np.full(3, 1.0), 0.01)
    profs = standard_profiles(seed).values()
    jobs = {lab: [(mdl, step_currents(bp.profile, dt_s, bp.duration_s), dt_s) for bp in profs]
            for lab, mdl in models.items()}
    sim_s = sum(math.floor(bp.duration_s / dt_s + 1e-9) * dt_s for bp in profs)
    w = cost_repeats(jobs, rounds, seed)
    r = w[a] / w[b]
    rng = np.random.default_rng(seed)
    boot = np.median(r[rng.integers(0, r.size, (n_boot, r.size))], axis=1)
    return {"preset": pre.name, "a": a, "b": b, "dt_ms": dt_s * 1e3, "rounds": rounds,
            "a_best_ms_per_sim_s": 1e3 * float(w[a].min() / sim_s), "a_median_ms_per_sim_s": 1e3 * float(np.median(w[a]) / sim_s),
            "b_best_ms_per_sim_s": 1e3 * float(w[b].min() / sim_s), "b_median_ms_per_sim_s": 1e3 * float(np.median(w[b]) / sim_s),
            "ratio_best": float(w[a].min() / w[b].min()), "ratio_median": float(np.median(r)),
            "ratio_p10": float(np.percentile(r, 10)), "ratio_p90": float(np.percentile(r, 90)),
            "ratio_median_ci95_lo": float(np.percentile(boot, 2.5)), "ratio_median_ci95_hi": float(np.percentile(boot, 97.5)),
            "share_a_cheaper": float(np.mean(r < 1.0))}


def markdown_duels(duels: Sequence[dict]) -> str:
    lines = ["| preset | a / b | rounds | a best / median ms per sim s | b best / median | ratio a/b: best-of-N | "
             "paired median [10 %, 90 %] | 95 % CI of the median | rounds a cheaper |",
             "|---|---|---:|---|---|---:|---|---|---:|"]
    for d in duels:
        lines.append(f"| {d['preset']} | {d['a']} / {d['b']} | {d['rounds']} | {d['a_best_ms_per_sim_s']:.4g} / "
                     f"{d['a_median_ms_per_sim_s']:.4g} | {d['b_best_ms_per_sim_s']:.4g} / {d['b_median_ms_per_sim_s']:.4g} | "
                     f"{d['ratio_best']:.3f} | {d['ratio_median']:.3f} [{d['ratio_p10']:.3f}, {d['ratio_p90']:.3f}] | "
                     f"[{d['ratio_median_ci95_lo']:.3f}, {d['ratio_median_ci95_hi']:.3f}] | "
                     f"{100 * d['share_a_cheaper']:.0f} % |")
    return "\n".join(lines)


def reference_floor(preset: str | Preset, bp: BenchProfile, rtol: float = 1e-12, atol: float = 1e-12) -> dict:
    """How far the reference itself is from a tighter solve (its error floor)."""
    pre = load_preset(preset)
    a = reference_run(pre, bp)
    b = reference_run(pre, bp, rtol=rtol, atol=atol)
    closed_m, open_m = thresholds(pre)
    ma, mb = grip_cycle(a, bp, closed_m, open_m), grip_cycle(b, bp, closed_m, open_m)
    e = state_errors(a, b)
    e.update({f"err_{k}": abs(ma[k] - mb[k]) for k in ma})
    return e


# ------------------------------------------------------------------ aggregation, Pareto, targets
SUMMARY_ERRORS = ("err_T_K", "err_theta_deg", "err_F_N", "err_close_latency_s", "err_open_latency_s",
                  "err_cycle_time_s", "err_cycle_rel")


def summarize(rows: Iterable[Row], costs: dict | None = None) -> list[dict]:
    """Aggregate over profiles per (preset, method, dt): max of each error, total wall time over
    total simulated time.

    ``costs[preset][method]``: per-round wall time per simulated second at the env's dt
    (:func:`cost_repeats`); where given, the entry at that dt takes its best-of-N as
    ``wall_per_sim_s`` and records the spread (median, max over the rounds) and the paired
    ratio to ``full`` (median, 10th and 90th percentile, share of rounds it was cheaper)."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r.preset, r.method, r.dt_ms), []).append(r)
    out = []
    for (preset, method, dt_ms), rs in groups.items():
        flats = [r.flat() for r in rs]
        d = {"preset": preset, "method": method, "kind": rs[0].kind, "integrator": rs[0].integrator,
             "substep_ms": rs[0].substep_ms, "dt_ms": dt_ms, "h_ms": rs[0].h_ms,
             "n_profiles": len(rs), "stable": int(all(r.stable for r in rs)),
             "wall_per_sim_s": sum(r.wall_s for r in rs) / sum(r.sim_s for r in rs),
             "steps_per_s": sum(r.n_steps for r in rs) / sum(r.wall_s for r in rs)}
        for k in SUMMARY_ERRORS:
            vals = [f[k] for f in flats if not math.isnan(f[k])]
            d[k] = max(vals) if vals else math.nan
        c = (costs or {}).get(preset, {})
        if method in c and abs(dt_ms - DEFAULT_DT_S * 1e3) < 1e-9:
            w = np.asarray(c[method])
            d["wall_per_sim_s"] = float(np.min(w))
            d["steps_per_s"] = 1.0 / (DEFAULT_DT_S * d["wall_per_sim_s"])
            d["cost_rounds"] = int(w.size)
            d["wall_median_per_sim_s"] = float(np.median(w))
            d["wall_max_per_sim_s"] = float(np.max(w))
            d["_cost_rounds"] = w
            if DEFAULT_METHOD in c:
                ratio = w / np.asarray(c[DEFAULT_METHOD])
                d["ratio_vs_full_median"] = float(np.median(ratio))
                d["ratio_vs_full_p10"] = float(np.percentile(ratio, 10))
                d["ratio_vs_full_p90"] = float(np.percentile(ratio, 90))
                d["share_cheaper_than_full"] = float(np.mean(ratio < 1.0))
        out.append(d)
    mark_pareto(out)
    return out


def _cost_order(a: dict, b: dict, tol: float) -> tuple[bool, bool]:
    """(a no dearer than b, a clearly cheaper than b).

    With repeated paired timings of both (``_cost_rounds``, :func:`cost_repeats`) the decision
    uses the per-round ratios r_k = a_k / b_k: a is no dearer when the median ratio is <= 1
    within the ratio's own noise (half its 10-90 % spread), and clearly cheaper when it was
    cheaper in at least 90 % of the rounds (r_k < 1). Otherwise the best-of-N costs with the
    relative tolerance ``tol``."""
    ra, rb = a.get("_cost_rounds"), b.get("_cost_rounds")
    if ra is not None and rb is not None and len(ra) == len(rb) and len(ra) >= 5:
        r = np.asarray(ra) / np.asarray(rb)
        half = 0.5 * (np.percentile(r, 90) - np.percentile(r, 10))
        return bool(np.median(r) <= 1 + half), bool(np.mean(r < 1.0) >= 0.9)
    ca, cb = a["wall_per_sim_s"], b["wall_per_sim_s"]
    return ca <= cb * (1 + tol), ca < cb * (1 - tol)


def _dominates(a: dict, b: dict, keys: Sequence[str], tol: float) -> bool:
    """a dominates b: no dearer (:func:`_cost_order`) and no worse in every error of ``keys``,
    and strictly better in at least one error or clearly cheaper."""
    no_dearer, cheaper = _cost_order(a, b, tol)
    if not no_dearer:
        return False
    ea = [a[k] for k in keys]
    eb = [b[k] for k in keys]
    if any(x > y for x, y in zip(ea, eb)):
        return False
    return any(x < y for x, y in zip(ea, eb)) or cheaper


def pareto_mask(points: Sequence[dict], keys: Sequence[str], tol: float = 0.0) -> list[bool]:
    """True for the points no other stable point dominates (cost vs the errors ``keys``)."""
    ok = [p for p in points if p["stable"]]
    return [bool(p["stable"]) and not any(_dominates(q, p, keys, tol) for q in ok if q is not p) for p in points]


def mark_pareto(summary: list[dict], tol: float = 0.0) -> None:
    """Add ``pareto_theta`` (cost vs joint-angle error) and ``pareto_all`` (cost vs the
    temperature, angle, force and cycle-time errors together) among the methods at the same
    preset and control dt (the control dt is the controller's choice, not the simulator's;
    errors are measured at the control steps, so only equal dts compare like with like)."""
    for key in {(s["preset"], s["dt_ms"]) for s in summary}:
        pts = [s for s in summary if (s["preset"], s["dt_ms"]) == key]
        for name, keys in (("pareto_theta", ("err_theta_deg",)),
                           ("pareto_all", ("err_T_K", "err_theta_deg", "err_F_N", "err_cycle_time_s"))):
            for p, m in zip(pts, pareto_mask(pts, keys, tol)):
                p[name] = int(m)


def check_targets(summary: Sequence[dict], method: str = DEFAULT_METHOD, dt_ms: float = DEFAULT_DT_S * 1e3
                  ) -> list[dict]:
    """The default method at the env's dt against the targets, per preset (measured values)."""
    out = []
    for s in summary:
        if s["method"] != method or abs(s["dt_ms"] - dt_ms) > 1e-9:
            continue
        if math.isnan(s["err_cycle_time_s"]):
            cyc_ok = None        # no profile completes a grip cycle on this preset: nothing to measure
        else:
            cyc_ok = s["err_cycle_rel"] <= TARGETS["cycle_rel"] or s["err_cycle_time_s"] <= TARGETS["cycle_abs_s"]
        out.append({"preset": s["preset"], "err_cycle_time_s": s["err_cycle_time_s"],
                    "err_cycle_rel": s["err_cycle_rel"], "cycle_ok": cyc_ok,
                    "err_theta_deg": s["err_theta_deg"], "theta_ok": s["err_theta_deg"] <= TARGETS["theta_deg"],
                    "err_T_K": s["err_T_K"], "T_ok": s["err_T_K"] <= TARGETS["T_K"],
                    "pareto_theta": bool(s.get("pareto_theta")), "pareto_all": bool(s.get("pareto_all"))})
    return out


# ------------------------------------------------------------------ output
def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf"
        return f"{v:.6g}"
    return str(v)


def write_csv(dicts: Sequence[dict], path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for d in dicts:
        keys += [k for k in d if k not in keys and not k.startswith("_")]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for d in dicts:
            w.writerow({k: _fmt(d.get(k, "")) for k in keys})  # (private "_" keys are not written)


def _sci(v: float, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if math.isinf(v):
        return "diverged"
    if v == 0:
        return "0"
    return f"{v:.{digits}e}" if (abs(v) < 1e-2 or abs(v) >= 1e4) else f"{v:.{digits + 1}g}"


def markdown_summary(summary: Sequence[dict], preset: str, dt_ms: float | None = None) -> str:
    """Table of the aggregated errors and cost of one preset (all methods; one dt or all)."""
    hdr = ("| method | dt ms | h ms | max dT K | max dθ deg | max dF N | close lat. err s | open lat. err s | "
           "cycle err s | cycle err % | wall ms / sim s | steps/s | Pareto |")
    lines = [hdr, "|" + "---|" * 2 + "---:|" * 11]
    lines[1] = "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"
    for s in summary:
        if s["preset"] != preset or (dt_ms is not None and abs(s["dt_ms"] - dt_ms) > 1e-9):
            continue
        par = ("θ+all" if s.get("pareto_all") else "θ") if s.get("pareto_theta") else ("all" if s.get("pareto_all")
                                                                                      else "")
        lines.append(f"| {s['method']} | {s['dt_ms']:g} | {s['h_ms']:.3g} | {_sci(s['err_T_K'])} | "
                     f"{_sci(s['err_theta_deg'])} | {_sci(s['err_F_N'])} | {_sci(s['err_close_latency_s'])} | "
                     f"{_sci(s['err_open_latency_s'])} | {_sci(s['err_cycle_time_s'])} | "
                     f"{_sci(100 * s['err_cycle_rel'])} | {1e3 * s['wall_per_sim_s']:.3g} | "
                     f"{s['steps_per_s']:,.0f} | {par} |")
    return "\n".join(lines)


def markdown_default(rows: Sequence[Row], method: str = DEFAULT_METHOD, dt_ms: float = DEFAULT_DT_S * 1e3) -> str:
    """Per-profile errors of the default method at the env's dt (both presets)."""
    lines = ["| preset | profile | max dT K | max dθ deg | max dF N | ref close s | close err s | ref open s | "
             "open err s | ref cycle s | cycle err s | cycle err % |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r.method != method or abs(r.dt_ms - dt_ms) > 1e-9:
            continue
        f = r.flat()
        lines.append(f"| {r.preset} | {r.profile} | {_sci(f['err_T_K'])} | {_sci(f['err_theta_deg'])} | "
                     f"{_sci(f['err_F_N'])} | {f['ref_close_latency_s']:.3f} | {_sci(f['err_close_latency_s'])} | "
                     f"{f['ref_open_latency_s']:.3f} | {_sci(f['err_open_latency_s'])} | "
                     f"{f['ref_cycle_time_s']:.3f} | {_sci(f['err_cycle_time_s'])} | "
                     f"{_sci(100 * f['err_cycle_rel'])} |")
    return "\n".join(lines)


def markdown_targets(checks: Sequence[dict]) -> str:
    ok = lambda b: "n/a: no profile completes a grip cycle" if b is None else ("met" if b else "**MISSED**")  # noqa: E731
    lines = ["| preset | cycle-time error (target ≤ 1 % or ≤ 10 ms) | joint-angle error (≤ 0.5°) | "
             "temperature error (≤ 0.05 K) | on Pareto front (θ / all) |", "|---|---|---|---|---|"]
    for c in checks:
        cyc = ("" if c["cycle_ok"] is None else
               f"{1e3 * c['err_cycle_time_s']:.3g} ms = {100 * c['err_cycle_rel']:.3g} % ")
        lines.append(f"| {c['preset']} | {cyc}({ok(c['cycle_ok'])}) | {c['err_theta_deg']:.3g}° ({ok(c['theta_ok'])}) | "
                     f"{_sci(c['err_T_K'])} K ({ok(c['T_ok'])}) | "
                     f"{'yes' if c['pareto_theta'] else 'no'} / {'yes' if c['pareto_all'] else 'no'} |")
    return "\n".join(lines)


def markdown_ablation(summary: Sequence[dict], presets: Sequence[str], dt_ms: float = DEFAULT_DT_S * 1e3,
                      ms: Sequence[Method] | None = None) -> str:
    """What each scene/ablation drops, what it costs in error and saves in time (vs ``full``)."""
    ms = ms or methods()
    lab = {m.label: m for m in ms}
    lines = ["| preset | scene | drops | max dθ deg | max dT K | cycle err s | wall ms / sim s | time saved vs full |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for preset in presets:
        by = {s["method"]: s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9}
        base = by.get(DEFAULT_METHOD)
        for m in ms:
            if m.kind == "integrator":
                continue
            s = by.get(m.label)
            if s is None:
                if m.label in lab and not m.applies_to(load_preset(preset)):
                    lines.append(f"| {preset} | {m.label} | {m.drops} | — | — | — | — | no-op: the preset has none |")
                continue
            saved = (1 - s["wall_per_sim_s"] / base["wall_per_sim_s"]) * 100 if base else math.nan
            lines.append(f"| {preset} | {m.label} | {m.drops} | {_sci(s['err_theta_deg'])} | {_sci(s['err_T_K'])} | "
                         f"{_sci(s['err_cycle_time_s'])} | {1e3 * s['wall_per_sim_s']:.3g} | "
                         f"{'—' if m.label == DEFAULT_METHOD else f'{saved:.0f} %'} |")
    return "\n".join(lines)


def markdown_pareto(summary: Sequence[dict], preset: str, dt_ms: float = DEFAULT_DT_S * 1e3,
                    key: str = "pareto_theta") -> str:
    """The Pareto front (cost vs joint-angle error by default) at one control dt, cheapest first."""
    pts = sorted((s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9 and s.get(key)),
                 key=lambda s: s["wall_per_sim_s"])
    lines = ["| method | wall ms / sim s | max dθ deg | max dT K | cycle err s |", "|---|---:|---:|---:|---:|"]
    for s in pts:
        name = f"**{s['method']}**" if s["method"] == DEFAULT_METHOD else s["method"]
        lines.append(f"| {name} | {1e3 * s['wall_per_sim_s']:.3g} | {_sci(s['err_theta_deg'])} | {_sci(s['err_T_K'])} | "
                     f"{_sci(s['err_cycle_time_s'])} |")
    return "\n".join(lines)


def markdown_costs(summary: Sequence[dict], preset: str, dt_ms: float = DEFAULT_DT_S * 1e3) -> str:
    """Repeated paired cost measurement at one dt: best-of-N, median and max over the rounds,
    the paired ratio to ``full`` and the errors (cheapest first)."""
    pts = sorted((s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9
                  and s.get("cost_rounds")), key=lambda s: s["wall_per_sim_s"])
    if not pts:
        return "(no repeated cost measurement)"
    n = int(pts[0]["cost_rounds"])
    lines = [f"| method | best of {n} ms / sim s | median | max | ratio to full: median [10 %, 90 %] | "
             "rounds cheaper than full | max dθ deg | max dT K | cycle err s | Pareto |",
             "|---|---:|---:|---:|---|---:|---:|---:|---:|:---:|"]
    for s in pts:
        name = f"**{s['method']}**" if s["method"] == DEFAULT_METHOD else s["method"]
        par = ("θ+all" if s.get("pareto_all") else "θ") if s.get("pareto_theta") else ("all" if s.get("pareto_all")
                                                                                      else "")
        rat = ("—" if s["method"] == DEFAULT_METHOD or "ratio_vs_full_median" not in s else
               f"{s['ratio_vs_full_median']:.3f} [{s['ratio_vs_full_p10']:.3f}, {s['ratio_vs_full_p90']:.3f}]")
        share = ("—" if s["method"] == DEFAULT_METHOD or "share_cheaper_than_full" not in s else
                 f"{100 * s['share_cheaper_than_full']:.0f} %")
        lines.append(f"| {name} | {1e3 * s['wall_per_sim_s']:.4g} | {1e3 * s['wall_median_per_sim_s']:.4g} | "
                     f"{1e3 * s['wall_max_per_sim_s']:.4g} | {rat} | {share} | {_sci(s['err_theta_deg'])} | "
                     f"{_sci(s['err_T_K'])} | {_sci(s['err_cycle_time_s'])} | {par} |")
    return "\n".join(lines)


def dominators(summary: Sequence[dict], preset: str, method: str = DEFAULT_METHOD,
               dt_ms: float = DEFAULT_DT_S * 1e3) -> dict[str, list[str]]:
    """The methods that dominate ``method`` at one dt, for the angle error alone and for all errors."""
    pts = [s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9]
    me = next((s for s in pts if s["method"] == method), None)
    out = {"theta": [], "all": []}
    if me is None:
        return out
    for name, keys in (("theta", ("err_theta_deg",)),
                       ("all", ("err_T_K", "err_theta_deg", "err_F_N", "err_cycle_time_s"))):
        out[name] = [q["method"] for q in pts if q is not me and q["stable"] and _dominates(q, me, keys, 0.0)]
    return out


def plot_work_precision(summary: Sequence[dict], path: str | Path, presets: Sequence[str] | None = None) -> None:
    """Error against cost (log-log), one line per method through its control dts; the env's
    default (full, dt 20 ms) starred; target levels dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(presets or dict.fromkeys(s["preset"] for s in summary))
    panels = (("err_theta_deg", "max |Δθ| (deg)", TARGETS["theta_deg"]),
              ("err_T_K", "max |ΔT| (K)", TARGETS["T_K"]),
              ("err_cycle_time_s", "cycle-time error (s)", TARGETS["cycle_abs_s"]))
    fig, axes = plt.subplots(len(presets), len(panels), figsize=(5.2 * len(panels), 4.3 * len(presets)),
                             squeeze=False)
    labels = list(dict.fromkeys(s["method"] for s in summary))
    cmap = plt.get_cmap("tab20")
    floor = 1e-12
    for i, preset in enumerate(presets):
        for j, (key, ylabel, target) in enumerate(panels):
            ax = axes[i][j]
            for c, lab in enumerate(labels):
                pts = sorted((s for s in summary if s["preset"] == preset and s["method"] == lab and s["stable"]),
                             key=lambda s: s["dt_ms"])
                if not pts:
                    continue
                x = [p["wall_per_sim_s"] for p in pts]
                y = [max(p[key], floor) if math.isfinite(p[key]) else math.nan for p in pts]
                style = "-" if pts[0]["kind"] != "ablation" else "--"
                ax.plot(x, y, style, marker="o", ms=3, color=cmap(c % 20), lw=2.2 if lab == DEFAULT_METHOD else 1,
                        label=lab)
                for p, xx, yy in zip(pts, x, y):
                    if lab == DEFAULT_METHOD and abs(p["dt_ms"] - DEFAULT_DT_S * 1e3) < 1e-9:
                        ax.plot([xx], [yy], "*", ms=16, color="k", zorder=5, label="env default (dt 20 ms)")
            ax.axhline(target, color="r", ls=":", lw=1)
            if not any(np.isfinite(ln.get_ydata()).any() for ln in ax.get_lines()[:-1]):
                ax.text(0.5, 0.5, "no data (no grip cycle completes)", ha="center", transform=ax.transAxes)
            else:
                ax.set_xscale("log")
                ax.set_yscale("log")
            ax.set_xlabel("wall time per simulated second (s/s)")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{preset}: {ylabel}")
            ax.grid(True, which="both", alpha=0.3)
    h, lab = axes[0][0].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=min(6, len(lab)), fontsize=8)
    fig.suptitle("work–precision: error against the reference (max over the standard profiles) vs cost; "
                 "points along a line: dt = 1, 5, 10, 20, 50 ms (right to left)")
    fig.tight_layout(rect=(0, 0.12, 1, 0.96))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pareto(summary: Sequence[dict], path: str | Path, dt_ms: float = DEFAULT_DT_S * 1e3,
                presets: Sequence[str] | None = None) -> None:
    """Cost vs max joint-angle error of every method at one control dt (the env's 20 ms), the
    Pareto front drawn as a staircase, the env default starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(presets or dict.fromkeys(s["preset"] for s in summary))
    fig, axes = plt.subplots(1, len(presets), figsize=(6.5 * len(presets), 5.0), squeeze=False)
    for ax, preset in zip(axes[0], presets):
        pts = [s for s in summary if s["preset"] == preset and abs(s["dt_ms"] - dt_ms) < 1e-9 and s["stable"]]
        for s in pts:
            star = s["method"] == DEFAULT_METHOD
            ax.plot(s["wall_per_sim_s"], s["err_theta_deg"], "*" if star else "o", ms=15 if star else 5,
                    color="k" if star else ("tab:red" if s.get("pareto_theta") else "tab:gray"), zorder=4)
            ax.annotate(s["method"], (s["wall_per_sim_s"], s["err_theta_deg"]), fontsize=7, xytext=(4, 3),
                        textcoords="offset points")
        front = sorted((s for s in pts if s.get("pareto_theta")), key=lambda s: s["wall_per_sim_s"])
        if front:
            ax.step([s["wall_per_sim_s"] for s in front], [s["err_theta_deg"] for s in front], where="post",
                    color="tab:red", lw=1, alpha=0.6)
        ax.axhline(TARGETS["theta_deg"], color="r", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per simulated second (s/s)")
        ax.set_ylabel("max |Δθ| (deg), max over the standard profiles")
        ax.set_title(f"{preset}: methods at dt = {dt_ms:g} ms (red: Pareto front)")
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(rows: Sequence[Row], summary: Sequence[dict], floors: dict | None = None,
           profs: dict[str, BenchProfile] | None = None) -> str:
    """The markdown report (the tables of docs/benchmarks.md)."""
    presets = list(dict.fromkeys(r.preset for r in rows))
    out = ["# Accuracy benchmark", ""]
    if profs:
        out += ["Profiles:", ""] + [f"* `{p.name}` ({p.duration_s:g} s): {p.description}" for p in profs.values()]
        out.append("")
    out += ["## Targets (default scene `full`, ROS2 h ≤ 5 ms, env dt 20 ms)", "", markdown_targets(check_targets(summary)),
            "", "## Default method per profile (dt 20 ms)", "", markdown_default(rows), "",
            "## Scenes and ablations (dt 20 ms)", "", markdown_ablation(summary, presets), ""]
    if floors:
        out += ["## Reference error floor (rtol 1e-11 vs 1e-12)", "",
                "| preset / profile | dT K | dθ deg | dF N | cycle s |", "|---|---:|---:|---:|---:|"]
        for k, e in floors.items():
            out.append(f"| {k} | {_sci(e['err_T_K'])} | {_sci(e['err_theta_deg'])} | {_sci(e['err_F_N'])} | "
                       f"{_sci(e['err_cycle_time_s'])} |")
        out.append("")
    for p in presets:
        dom = dominators(summary, p)
        out += [f"## Cost at dt 20 ms: paired repeats, preset `{p}`", "", markdown_costs(summary, p), "",
                f"`full` dominated on θ by: {', '.join(dom['theta']) or 'none'}; on all errors by: "
                f"{', '.join(dom['all']) or 'none'}", ""]
    for p in presets:
        out += [f"## Pareto front at dt 20 ms (cost vs max dθ), preset `{p}`", "", markdown_pareto(summary, p), ""]
    for p in presets:
        out += [f"## All methods, preset `{p}`", "", markdown_summary(summary, p), ""]
    return "\n".join(out)


def load_summary(path: str | Path) -> list[dict]:
    """Read ``accuracy_summary.csv`` back (numbers as floats)."""
    out = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            d: dict = {}
            for k, v in row.items():
                try:
                    d[k] = float(v)
                except ValueError:
                    d[k] = v
            out.append(d)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = _Parser(prog="sma-grip bench accuracy",
                                 description="accuracy benchmark: error vs the reference mode and cost, per "
                                             "scene x integrator x control dt")
    ap.add_argument("--quick", action="store_true", help="fewer methods, dts and profiles (~1 min)")
    ap.add_argument("--presets", default=",".join(PRESETS), help="comma-separated presets (default: thesis,default)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random profile")
    ap.add_argument("--out", default="runs/bench", help="output directory")
    ap.add_argument("--cost-rounds", type=int, default=None,
                    help="paired timing rounds of every method at the env's dt 20 ms (default 15, --quick 3; 0: off)")
    ap.add_argument("--duel-rounds", type=int, default=41,
                    help="paired rounds of the no_coriolis vs full cost duel (0: off; off with --quick)")
    ap.add_argument("--duel-only", action="store_true",
                    help="only run the no_coriolis vs full cost duel: OUT/cost_duel.csv, OUT/cost_duel.md")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--no-floor", action="store_true", help="skip the reference error-floor check")
    ap.add_argument("--replot", action="store_true", help="only redraw the plots from OUT/accuracy_summary.csv")
    args = ap.parse_args(argv)
    presets = [p.strip() for p in args.presets.split(",") if p.strip()]
    out = Outputs.check_dir(args.out, "--out")   # before the work; every file written at the end, or none
    if args.replot:
        summary = load_summary(out / "accuracy_summary.csv")
        with Outputs() as o:
            plot_work_precision(summary, o.path(out / "work_precision.png"))
            plot_pareto(summary, o.path(out / "pareto_dt20ms.png"))
        print(f"wrote {out / 'work_precision.png'}, {out / 'pareto_dt20ms.png'}")
        return 0
    t0 = time.perf_counter()
    duels = []
    if args.duel_only or (args.duel_rounds and not args.quick):
        duels = [cost_duel(p, rounds=args.duel_rounds, seed=args.seed) for p in presets]
        with Outputs() as o:
            write_csv(duels, o.path(out / "cost_duel.csv"))
            o.write_text(out / "cost_duel.md", "# Cost duel: no_coriolis vs full at dt 20 ms (paired rounds)\n\n"
                         + markdown_duels(duels) + "\n")
        print(markdown_duels(duels))
        if args.duel_only:
            return 0
    rows, refs = run(presets, quick=args.quick, seed=args.seed, cost_rounds=args.cost_rounds)
    summary = summarize(rows, {k[1]: v for k, v in refs.items() if k[0] == "cost"})
    floors = None
    if not (args.quick or args.no_floor):
        bp = standard_profiles(args.seed)["experiment_1.7A_3s"]
        floors = {f"{p} / {bp.name}": reference_floor(p, bp) for p in presets}
    text = report(rows, summary, floors, standard_profiles(args.seed))
    if duels:
        text += "\n## Cost duel: no_coriolis vs full at dt 20 ms (paired rounds)\n\n" + markdown_duels(duels) + "\n"
    with Outputs() as o:
        write_csv([r.flat() for r in rows], o.path(out / "accuracy.csv"))
        write_csv(summary, o.path(out / "accuracy_summary.csv"))
        if not args.no_plot:
            plot_work_precision(summary, o.path(out / "work_precision.png"))
            plot_pareto(summary, o.path(out / "pareto_dt20ms.png"))
        o.write_text(out / "accuracy.md", text + "\n")
    print(markdown_targets(check_targets(summary)))
    print(f"wrote {out / 'accuracy.csv'}, {out / 'accuracy_summary.csv'}, {out / 'accuracy.md'}"
          + ("" if args.no_plot else f", {out / 'work_precision.png'}, {out / 'pareto_dt20ms.png'}")
          + f" in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
