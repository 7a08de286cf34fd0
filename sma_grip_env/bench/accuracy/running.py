"""Accuracy benchmark, running: the profiles, the methods compared, the fixed-step and
reference runs, the error metrics and the benchmark rows (see :mod:`sma_grip_env.bench.accuracy`)."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ... import system as S
from ...envs.task import TaskConfig, compile_task
from ...integrators import Integrator
from ...params import Preset, load_preset
from ...physics._jit import njit
from ...reference import simulate_reference
from ...simulate import CurrentProfile

__all__ = [
    "PRESETS", "DTS_S", "QUICK_DTS_S", "REF_DT_S", "REF_RTOL", "REF_ATOL", "REF_RTOL_SHIFTED",
    "DEFAULT_METHOD", "DEFAULT_DT_S", "TARGETS", "BenchProfile", "pwm_profile", "random_profile",
    "standard_profiles", "Method", "methods", "Trajectory", "step_currents", "run_kernel", "fixed_step_run",
    "time_runs", "cost_repeats", "reference_run", "grip_cycle", "state_errors", "thresholds", "Row", "run",
    "cost_duel", "reference_floor",
]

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
                  sc.finger_dynamics, Integrator[sc.integrator], sc.coriolis, model.relax, model.linear_thermal)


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
    if np.any(model.kinetics.stress_shift_M_K_per_N > 0) or np.any(model.kinetics.stress_shift_A_K_per_N > 0):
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
