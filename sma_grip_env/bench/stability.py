"""Numerical stress tests: adversarial actions, extreme but valid parameters, long batched runs,
extreme inputs up to the accepted limits (currents to ``CURRENT_LIMIT_A``, the ends of the
convection and control-step ranges: :func:`extreme_scenarios`), and the stability limits of
the explicit integrators.

Invariants checked on every control step of every env (:func:`stress_run`):

* every state entry finite (no NaN, no inf);
* austenite fraction within [0, 1];
* from an ambient start with currents >= 0, the wire never below ambient: T >= T_amb - 1e-9 K;
* joint angles bounded: within the envelope of the finger's response to instantaneous
  austenite-fraction steps 0 <-> 1 (harsher than any current can produce; :func:`angle_envelope`),
  widened by ``ANGLE_MARGIN_DEG``;
* the thermal energy balance, Joule input = stored (sensible + latent) + convected (and
  radiated), closing to ``ENERGY_RTOL`` of the Joule input accumulated over the run. The
  convected energy is reconstructed independently of the step kernel: for the linear wire
  (``thesis``: constant R and h, no latent heat) from the exact solution over the control
  step; otherwise by re-running the thermal sub-steps of the control step with
  :func:`sma_grip_env.physics.thermal.enthalpy_step_1` (the energy terms of
  :func:`~sma_grip_env.physics.thermal.step_enthalpy`, batched) from the kernel's state.

Explicit schemes (:func:`measured_limit`, :func:`predicted_limit`): the largest finger
sub-step h at which Euler / RK4 still follow the dynamics (bisection on a closing and
opening protocol), beside the linear-stability prediction from the eigenvalues of the
finger Jacobian along the trajectory; ROS2 (L-stable) is run far beyond those limits.

Run ``python -m sma_grip_env.bench.stability [--quick] [--out runs/bench]``: writes
``stability.csv``, ``stability_limits.csv`` and ``stability.md``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import system as S
from ..params import Preset, load_preset, override
from ..params.limits import CURRENT_LIMIT_A, TASK, THERMAL
from ..physics import thermal
from ..physics.finger import scalar_model
from ..integrators import Integrator
from ..physics._jit import njit
from ..cli import _Parser
from ..outputs import Outputs
from .accuracy import run_kernel, write_csv

T_FLOOR_TOL_K = 1e-9
ANGLE_MARGIN_DEG = 2.0
ENERGY_RTOL = 1e-9


# ------------------------------------------------------------------ actions
def action_random(I_max: float, seed: int = 0) -> Callable[[int, int], np.ndarray]:
    """Current uniform in [0, I_max], fresh every step and env."""
    rng = np.random.default_rng(seed)
    return lambda k, B: rng.uniform(0.0, I_max, B)


def action_bang_bang(I_max: float, seed: int = 0) -> Callable[[int, int], np.ndarray]:
    """Current 0 or I_max at random, every step and env."""
    rng = np.random.default_rng(seed)
    return lambda k, B: I_max * (rng.random(B) < 0.5)


def action_full(I_max: float) -> Callable[[int, int], np.ndarray]:
    """Full current all the time."""
    return lambda k, B: np.full(B, float(I_max))


def action_pwm(I_max: float) -> Callable[[int, int], np.ndarray]:
    """Current toggling every control step (I_max, 0, I_max, ...): 1 kHz switching at dt = 1 ms."""
    return lambda k, B: np.full(B, float(I_max) if k % 2 == 0 else 0.0)


ACTIONS = {"random": action_random, "bang_bang": action_bang_bang, "full": action_full, "pwm": action_pwm}


# ------------------------------------------------------------------ parameters
def with_convection(preset: Preset, h_W_m2K: float) -> Preset:
    """The preset with a constant convection coefficient (radiation kept)."""
    return override(preset, {"thermal": {"convection": "constant", "h_W_m2K": float(h_W_m2K)}},
                    name=f"{preset.name}+h{h_W_m2K:g}")


def with_stiff_flexures(preset: Preset, factor: float = 100.0) -> Preset:
    """The preset with flexures ``factor`` x stiffer (finger.E_Pa x factor)."""
    return override(preset, {"finger": {"E_Pa": preset.params.finger.E_Pa * factor}},
                    name=f"{preset.name}+E{factor:g}x")


def convection_batch(preset: Preset, B: int, lo: float = 1.0, hi: float = 1000.0, scene="full") -> S.Model:
    """A model of B envs with constant convection log-spaced from ``lo`` to ``hi`` W/m^2K (one
    thermal parameter set per env, :func:`sma_grip_env.system.with_parameter_sets`)."""
    hs = np.geomspace(lo, hi, B) if B > 1 else np.array([lo])
    sets = [with_convection(preset, h).params for h in hs]
    return S.with_parameter_sets(S.build_model(preset.params, scene), sets)


# ------------------------------------------------------------------ invariants
@njit
def _enthalpy_substeps(th, kin, T, xi, cur, dt, n_sub):
    """Re-run the thermal sub-steps of one control step for every env (per-env parameters);
    returns (T, xi, joule, convected, latent) summed over the sub-steps."""
    B = T.shape[0]
    h = dt / n_sub
    per_env = th.T_amb_K.shape[0] > 1
    oT = np.empty(B)
    ox = np.empty(B)
    oJ = np.empty(B)
    oC = np.empty(B)
    oL = np.empty(B)
    for e in range(B):
        p = e if per_env else 0
        oT[e], ox[e], oJ[e], oC[e], oL[e] = thermal.substeps_1(th, kin, p, T[e], xi[e], cur[e], h, n_sub, 0.0, 0.0,
                                                              False)
    return oT, ox, oJ, oC, oL


def _per_env(a: np.ndarray, B: int) -> np.ndarray:
    return a if a.shape[0] == B else np.broadcast_to(a, (B,)).copy()


@njit
def _xi_driven(y0, xi_sched, h, fm, fo, coriolis, relax):
    """Finger alone (ROS2, step h) driven by a prescribed austenite fraction per step; returns
    the per-joint min and max of theta."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    y = y0.copy()
    for k in range(xi_sched.shape[0]):
        x = xi_sched[k]
        y = S.finger_step(Integrator.ros2, k * h, y, h, (x, x, k * h, h, fm, fo, coriolis, relax))
        th = np.array([y[0], y[1] - y[0], y[2] - y[1]])
        for j in range(3):
            lo[j] = min(lo[j], th[j])
            hi[j] = max(hi[j], th[j])
    return lo, hi


def xi_step_schedules(h: float, t_unit: float = 0.5) -> list[np.ndarray]:
    """Austenite-fraction inputs harsher than any current can make: instantaneous steps
    0 -> 1 -> 0 held ``t_unit`` each (0.5 s: the nominal finger settles in it), and square waves
    between 0 and 1 with half-periods of 2 %, 6 %, 20 % and 60 % of ``t_unit`` (10 ms to 0.3 s;
    the wire needs >~0.1 s to cool through its transformation band even at 1000 W/m^2K)."""
    n0 = int(round(t_unit / h))
    out = [np.concatenate([np.ones(n0), np.zeros(n0)])]
    for frac in (0.02, 0.06, 0.2, 0.6):
        n = max(1, int(round(frac * t_unit / h)))
        out.append(np.tile(np.concatenate([np.ones(n), np.zeros(n)]), max(2, int(round(1.0 / frac)))))
    return out


_ENVELOPES: dict = {}


def angle_envelope(model: S.Model, h: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) joint-angle bounds in rad: the static equilibria at xi = 0 and xi = 1 and the
    extremes of the finger's response (ROS2 at h <= 0.2 / |lambda_max|, 0.1 ms on the nominal
    fingers) to the austenite-fraction steps of
    :func:`xi_step_schedules` from the cold equilibrium, widened by ANGLE_MARGIN_DEG. The
    dynamic response overshoots the static envelope: a sudden pull snaps the distal joints
    shut and swings the proximal joint back (about 20 deg on the thesis finger)."""
    p = model.params
    key = (p.finger, p.force, model.scene.finger_dynamics, model.scene.coriolis, model.scene.gravity,
           model.scene.flexure_relaxation, h)
    if key in _ENVELOPES:
        return _ENVELOPES[key]
    model = S.build_model(p, model.scene)   # the finger and force law are shared by every env of a batch
    eq = np.stack([S.equilibrium_theta(0.0, model), S.equilibrium_theta(1.0, model)])
    lo, hi = eq.min(axis=0), eq.max(axis=0)
    if model.scene.finger_dynamics:
        s0 = S.initial_state(model, xi=0.0)
        y0 = S._pack(s0, model, 1)[0]
        lam = np.concatenate([finger_eigenvalues(model, y0, 0.0), finger_eigenvalues(model, y0, 1.0)])
        h = min(h, 0.2 / np.max(np.abs(lam)))
        t_unit = float(np.clip(5.0 / np.min(np.abs(lam.real)), 0.05, 0.5))   # ~5 slowest time constants
        for sched in xi_step_schedules(h, t_unit):
            # (the finger in its tuple form, as the env passes it: one compiled finger step for both)
            a, b = _xi_driven(y0, np.ascontiguousarray(sched, dtype=float), h, scalar_model(model.finger), model.force,
                              model.scene.coriolis, model.relax)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    m = math.radians(ANGLE_MARGIN_DEG)
    _ENVELOPES[key] = (lo - m, hi + m)
    return _ENVELOPES[key]


@dataclass
class StressResult:
    """Outcome of :func:`stress_run` (all checks over every step and env)."""

    name: str
    preset: str
    scene: str
    action: str
    n_envs: int
    n_steps: int
    dt_s: float
    I_max_A: float
    wall_s: float
    finite: bool
    failed_step: int           # first step with a non-finite state (-1: none)
    xi_min: float
    xi_max: float
    T_min_minus_amb_K: float   # min over the run of T - T_amb
    T_max_K: float
    theta_min_deg: float       # min over joints of (theta - lower bound), deg (>= 0: inside)
    theta_max_deg: float       # min over joints of (upper bound - theta), deg (>= 0: inside)
    overshoot_deg: float       # max excursion beyond the envelope before its margin, deg (0: inside)
    energy_joule_J: float
    energy_residual_J: float   # |sum of the per-step balance residuals|
    energy_abs_residual_J: float   # sum of |per-step residuals|
    energy_check: str          # "closed form" | "enthalpy" | "skipped"
    shadow_diff: float = 0.0   # max |T, xi (kernel) - T, xi (re-run thermal sub-steps)| (enthalpy check)
    note: str = ""

    @property
    def env_steps(self) -> int:
        return self.n_envs * self.n_steps

    @property
    def energy_rel(self) -> float:
        return self.energy_abs_residual_J / self.energy_joule_J if self.energy_joule_J > 0 else 0.0

    @property
    def ok(self) -> bool:
        return (self.finite and self.xi_min >= 0.0 and self.xi_max <= 1.0
                and self.T_min_minus_amb_K >= -T_FLOOR_TOL_K and self.theta_min_deg >= 0.0
                and self.theta_max_deg >= 0.0 and self.energy_rel <= ENERGY_RTOL)

    def flat(self) -> dict:
        d = dataclasses.asdict(self)
        d.update(env_steps=self.env_steps, energy_rel=self.energy_rel, ok=int(self.ok))
        return d


def stress_run(model: S.Model, action: Callable[[int, int], np.ndarray], dt_s: float, n_steps: int,
               n_envs: int, name: str = "", action_name: str = "", I_max_A: float = math.nan,
               energy: bool = True, state: S.State | None = None, preset: str = "") -> StressResult:
    """Step a batch of ``n_envs`` from the ambient initial state with :func:`system.step_with_energy`
    through ``n_steps`` control steps of ``action(k, B)`` currents, checking the invariants of
    the module docstring at every step. Stops at the first non-finite state."""
    B = n_envs
    th, kin = model.thermal, model.kinetics
    T_amb = _per_env(th.T_amb_K, B)
    state = S.initial_state(model, batch_shape=(B,)) if state is None else state
    lo, hi = angle_envelope(model)
    m = math.radians(ANGLE_MARGIN_DEG)
    n_sub = S.n_substeps(dt_s, model)
    linear = model.linear_thermal
    shifted = bool(np.any(kin.stress_shift_M_K_per_N > 0) or np.any(kin.stress_shift_A_K_per_N > 0))
    mc, mL = _per_env(th.heat_capacity_J_K, B), _per_env(th.latent_heat_J, B)
    G = _per_env(th.convection_scale, B) * _per_env(th.h_W_m2K, B) * _per_env(th.surface_area_m2, B)
    R = _per_env(th.R_ohm, B)
    xi_min, xi_max = math.inf, -math.inf
    Tmin, Tmax = math.inf, -math.inf
    dlo, dhi = math.inf, math.inf
    J_tot, res_sum, res_abs = 0.0, 0.0, 0.0
    finite, failed = True, -1
    shadow = 0.0
    t0 = time.perf_counter()
    for k in range(n_steps):
        cur = np.ascontiguousarray(action(k, B), dtype=float)
        new, joule, conv_kernel = S.step_with_energy_terms(state, cur, dt_s, model)
        ok = all(np.all(np.isfinite(v)) for v in new) and np.all(np.isfinite(joule))
        if not ok:
            finite, failed = False, k
            break
        if energy:
            if linear:
                # exact solution of m c T' = i^2 R - G (T - T_amb) over the step: the convected energy
                Tss = T_amb + cur * cur * R / G
                tau = mc / G
                conv = G * ((Tss - T_amb) * dt_s + (state.T_K - Tss) * tau * (-np.expm1(-dt_s / tau)))
                res = joule - mc * (new.T_K - state.T_K) - conv
            else:
                # the kernel's own convected heat: the stress shift of the transformation
                # temperatures (docs/model.md §3.2) reads the finger inside the step, which a
                # thermal-only re-run cannot replay
                res = joule - mc * (new.T_K - state.T_K) - mL * (new.xi - state.xi) - conv_kernel
                if not shifted:  # without it the thermal sub-steps re-run alone must agree
                    T1, x1, J1, conv, lat = _enthalpy_substeps(th, kin, state.T_K, state.xi, cur, dt_s, n_sub)
                    shadow = max(shadow, float(np.max(np.abs(T1 - new.T_K))), float(np.max(np.abs(x1 - new.xi))),
                                 float(np.max(np.abs(conv - conv_kernel))))
            J_tot += float(np.sum(joule))
            res_sum += float(np.sum(res))
            res_abs += float(np.sum(np.abs(res)))
        theta = S.fg.theta_from_q(new.q)
        xi_min = min(xi_min, float(new.xi.min()))
        xi_max = max(xi_max, float(new.xi.max()))
        Tmin = min(Tmin, float(np.min(new.T_K - T_amb)))
        Tmax = max(Tmax, float(new.T_K.max()))
        dlo = min(dlo, float(np.min(theta - lo)))
        dhi = min(dhi, float(np.min(hi - theta)))
        state = new
    wall = time.perf_counter() - t0
    n_done = n_steps if finite else failed
    return StressResult(
        name=name, preset=preset, scene=model.scene.name,
        action=action_name, n_envs=B, n_steps=n_done, dt_s=dt_s, I_max_A=I_max_A, wall_s=wall, finite=finite,
        failed_step=failed, xi_min=xi_min, xi_max=xi_max, T_min_minus_amb_K=Tmin, T_max_K=Tmax,
        theta_min_deg=math.degrees(dlo), theta_max_deg=math.degrees(dhi),
        overshoot_deg=max(0.0, math.degrees(m - min(dlo, dhi))) if math.isfinite(min(dlo, dhi)) else math.nan,
        energy_joule_J=J_tot, energy_residual_J=abs(res_sum), energy_abs_residual_J=res_abs,
        energy_check=("closed form" if linear else "enthalpy") if energy else "skipped", shadow_diff=shadow)


@dataclass(frozen=True)
class Scenario:
    name: str
    preset: str
    action: str
    I_max_A: float
    dt_s: float
    n_envs: int
    n_steps: int
    convection: tuple[float, float] | None = None   # (lo, hi) W/m^2K over the batch, None = preset's
    stiff: float = 1.0                               # finger.E_Pa multiplier
    scene: str = "full"
    seed: int = 0


def scenarios(quick: bool = False) -> list[Scenario]:
    """The stress scenarios of the benchmark: each preset under random, bang-bang, full-current
    and 1 kHz PWM actions at up to 10 A, with convection 1-1000 W/m^2K across the batch, dt from
    1e-4 to 0.5 s and 100x stiffer flexures. Full mode: 1e6 env-steps per long run."""
    k = 10 if quick else 1      # quick: 10x fewer envs or steps
    out = []
    for p in ("thesis", "default"):
        out += [
            Scenario(f"{p}/random 0-10 A, h 1-1000, dt 20 ms", p, "random", 10.0, 0.02, 1000 // k, 1000,
                     convection=(1.0, 1000.0)),
            Scenario(f"{p}/random 0-2.5 A (env I_max), dt 20 ms", p, "random", 2.5, 0.02, 1000 // k, 1000),
            Scenario(f"{p}/bang-bang 0 or 10 A, h 1-1000, dt 20 ms", p, "bang_bang", 10.0, 0.02, 1000 // k, 1000,
                     convection=(1.0, 1000.0)),
            Scenario(f"{p}/full 10 A for 3 min, h 1-1000, dt 20 ms", p, "full", 10.0, 0.02, 100 // k, 9000,
                     convection=(1.0, 1000.0)),
            Scenario(f"{p}/1 kHz PWM 10 A, dt 1 ms, h 1-1000", p, "pwm", 10.0, 1e-3, 100 // k, 10000,
                     convection=(1.0, 1000.0)),
            Scenario(f"{p}/1 kHz PWM 2.5 A, dt 1 ms", p, "pwm", 2.5, 1e-3, 100 // k, 10000),
            Scenario(f"{p}/random 0-10 A, dt 0.1 ms", p, "random", 10.0, 1e-4, 100 // k, 10000,
                     convection=(1.0, 1000.0)),
            Scenario(f"{p}/random 0-10 A, dt 0.5 s", p, "random", 10.0, 0.5, 100 // k, 1000,
                     convection=(1.0, 1000.0)),
            Scenario(f"{p}/random 0-10 A, dt 0.5 s, quasistatic", p, "random", 10.0, 0.5, 100 // k, 1000,
                     convection=(1.0, 1000.0), scene="quasistatic"),
            Scenario(f"{p}/flexures 100x stiffer, random 0-10 A, dt 20 ms", p, "random", 10.0, 0.02, 1000 // k,
                     1000, stiff=100.0),
            Scenario(f"{p}/flexures 100x stiffer, 1 kHz PWM 10 A, dt 1 ms", p, "pwm", 10.0, 1e-3, 100 // k, 10000,
                     stiff=100.0),
        ]
        out += extreme_scenarios(p, k)
    return out


def extreme_scenarios(p: str, k: int = 1) -> list[Scenario]:
    """Extreme inputs (issue 14): currents up to the accepted limit (params.limits.CURRENT_LIMIT_A)
    at the ends of the convection range (0.1-1e4 W/m^2K) and of the control-step range
    (0.1 ms, 1 s)."""
    I = CURRENT_LIMIT_A
    lo, hi = THERMAL["h_W_m2K"].lo, THERMAL["h_W_m2K"].hi
    dt_lo, dt_hi = TASK["dt_s"].lo, TASK["dt_s"].hi
    return [
        Scenario(f"{p}/extreme: random 0-{I:g} A (the limit), h {lo:g}-{hi:g}, dt 20 ms", p, "random", I, 0.02,
                 100 // k, 2000, convection=(lo, hi)),
        Scenario(f"{p}/extreme: bang-bang 0 or {I:g} A, dt 20 ms", p, "bang_bang", I, 0.02, 100 // k, 2000),
        Scenario(f"{p}/extreme: full {I:g} A, h {lo:g}-{hi:g}, dt {dt_hi:g} s", p, "full", I, dt_hi, 100 // k, 200,
                 convection=(lo, hi)),
        Scenario(f"{p}/extreme: PWM {I:g} A every step, dt {dt_lo * 1e3:g} ms", p, "pwm", I, dt_lo, 10, 10000),
        Scenario(f"{p}/extreme: random 0-{I:g} A, dt {dt_hi:g} s, quasistatic", p, "random", I, dt_hi, 100 // k, 200,
                 convection=(lo, hi), scene="quasistatic"),
    ]


def scenario_model(sc: Scenario) -> S.Model:
    pre = load_preset(sc.preset)
    if sc.stiff != 1.0:
        pre = with_stiff_flexures(pre, sc.stiff)
    if sc.convection is not None:
        model = convection_batch(pre, sc.n_envs, *sc.convection, scene=sc.scene)
    else:
        model = S.build_model(pre.params, sc.scene)
    return model


def run_scenario(sc: Scenario) -> StressResult:
    model = scenario_model(sc)
    act = ACTIONS[sc.action]
    fn = act(sc.I_max_A, sc.seed) if sc.action in ("random", "bang_bang") else act(sc.I_max_A)
    return stress_run(model, fn, sc.dt_s, sc.n_steps, sc.n_envs, name=sc.name, action_name=sc.action,
                      I_max_A=sc.I_max_A, preset=sc.preset)


# ------------------------------------------------------------------ explicit-scheme limits
PROTOCOL = ((0.0, 2.0), (3.0, 0.0))   # (t_start, current): 2 A for 3 s, then off
PROTOCOL_END_S = 5.0


def _protocol_currents(dt_s: float, end_s: float = PROTOCOL_END_S) -> np.ndarray:
    n = int(round(end_s / dt_s))
    t = np.arange(n) * dt_s
    cur = np.zeros(n)
    for ts, i in PROTOCOL:
        cur[t >= ts - 1e-12] = i
    return cur


def _theta_at(model: S.Model, h: float, end_s: float) -> tuple[np.ndarray, np.ndarray]:
    T, xi, Y, _ = run_kernel(model, _protocol_currents(h, end_s), h)
    t = np.arange(Y.shape[0]) * h
    return t, S.fg.theta_from_q(Y[:, 0:3])


def follows(preset: Preset, integrator: str, h: float, ref: tuple[np.ndarray, np.ndarray] | None = None,
            tol_deg: float = 1.0, end_s: float = PROTOCOL_END_S) -> tuple[bool, float]:
    """Run the protocol (2 A for 3 s, then off; control dt = sub-step = h) with ``integrator``;
    returns (stable, max |dtheta| deg vs ``ref`` = (t, theta) of a fine ROS2 run): stable when
    every state is finite and the angles stay within ``tol_deg`` of the reference."""
    model = S.build_model(preset.params, S.Scene("probe", integrator=integrator, substep_s=h))
    with np.errstate(all="ignore"):
        t, th = _theta_at(model, h, end_s)
        if not np.all(np.isfinite(th)):
            return False, math.inf
        if ref is None:
            return bool(np.max(np.abs(th)) < 2 * math.pi), math.nan
        tr, thr = ref
        err = max(float(np.max(np.abs(np.interp(t, tr, thr[:, j]) - th[:, j]))) for j in range(3))
    err = math.degrees(err)
    return err <= tol_deg, err


def fine_reference(preset: Preset, end_s: float = PROTOCOL_END_S, h: float = 2e-5):
    """A fine ROS2 run of the protocol (the yardstick of :func:`follows`)."""
    model = S.build_model(preset.params, S.Scene("fine", substep_s=h))
    return _theta_at(model, h, end_s)


def measured_limit(preset: Preset, integrator: str, lo: float, hi: float, rel: float = 0.01,
                   ref=None, end_s: float = PROTOCOL_END_S) -> tuple[float, float]:
    """Bisection (geometric) for the stability limit of ``integrator`` in [lo, hi] (lo must be
    stable, hi unstable): returns (largest stable h, smallest unstable h) found."""
    ref = fine_reference(preset, end_s, h=min(2e-5, lo)) if ref is None else ref
    if not follows(preset, integrator, lo, ref, end_s=end_s)[0]:
        raise ValueError(f"{integrator} is not stable at the lower bracket h = {lo}")
    if follows(preset, integrator, hi, ref, end_s=end_s)[0]:
        raise ValueError(f"{integrator} is still stable at the upper bracket h = {hi}")
    while hi / lo > 1 + rel:
        mid = math.sqrt(lo * hi)
        if follows(preset, integrator, mid, ref, end_s=end_s)[0]:
            lo = mid
        else:
            hi = mid
    return lo, hi


def stability_function(integrator: str, z):
    z = np.asarray(z, dtype=complex)
    if integrator == "euler":
        return 1 + z
    if integrator == "rk4":
        return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    raise ValueError(f"no stability function for {integrator!r}")


def ray_limit(integrator: str, lam: complex) -> float:
    """Largest h with |R(s lam)| <= 1 for all s in (0, h] (inf for lam = 0)."""
    if lam == 0:
        return math.inf
    s = np.geomspace(1e-6, 1e2, 600) / abs(lam)
    bad = np.abs(stability_function(integrator, s * lam)) > 1 + 1e-12
    if lam.real >= 0 and bad[0]:
        return 0.0
    if not np.any(bad):
        return math.inf
    k = int(np.argmax(bad))
    a, b = (s[k - 1] if k else 0.0), s[k]
    for _ in range(60):
        m = 0.5 * (a + b)
        if abs(stability_function(integrator, m * lam)) > 1 + 1e-12:
            b = m
        else:
            a = m
    return a


def finger_eigenvalues(model: S.Model, y: np.ndarray, xi: float) -> np.ndarray:
    """Eigenvalues of the finger Jacobian (:func:`system.finger_jac`) at state y and xi."""
    J = S.finger_jac(0.0, np.ascontiguousarray(y, dtype=float), xi, xi, 0.0, 1.0, scalar_model(model.finger), model.force,
                     model.scene.coriolis, model.relax)
    return np.linalg.eigvals(J)


def predicted_limit(preset: Preset, integrator: str, end_s: float = PROTOCOL_END_S, every_s: float = 0.05
                    ) -> tuple[float, complex]:
    """Linear-stability prediction: min over the protocol's (fine ROS2) trajectory and over the
    finger Jacobian's eigenvalues lam of the largest h with |R(h lam)| <= 1; returns (h, lam)."""
    model = S.build_model(preset.params, S.Scene("fine", substep_s=1e-4))
    h = 1e-4
    T, xi, Y, _ = run_kernel(model, _protocol_currents(h, end_s), h)
    stride = max(1, int(round(every_s / h)))
    best, lam_best = math.inf, 0j
    for k in range(0, Y.shape[0], stride):
        for lam in finger_eigenvalues(model, Y[k], float(xi[k])):
            hl = ray_limit(integrator, complex(lam))
            if hl < best:
                best, lam_best = hl, complex(lam)
    return best, lam_best


@dataclass
class LimitRow:
    preset: str
    finger: str
    integrator: str
    predicted_h_ms: float
    stiffest_eigenvalue: complex
    measured_stable_h_ms: float
    measured_unstable_h_ms: float
    ros2_checks: str

    def flat(self) -> dict:
        d = dataclasses.asdict(self)
        d["stiffest_eigenvalue"] = f"{self.stiffest_eigenvalue.real:.4g}{self.stiffest_eigenvalue.imag:+.4g}j"
        return d


def limits(presets: Sequence[str] = ("thesis", "default"), stiff: Sequence[float] = (1.0, 100.0),
           integrators: Sequence[str] = ("euler", "rk4"), log=print) -> list[LimitRow]:
    """Predicted and measured limits of the explicit schemes, and ROS2 run far past them."""
    rows = []
    for p in presets:
        for f in stiff:
            pre = load_preset(p) if f == 1.0 else with_stiff_flexures(load_preset(p), f)
            end_s = PROTOCOL_END_S
            ref = fine_reference(pre, end_s, h=2e-5 if f == 1.0 else 2e-6)
            for integ in integrators:
                t0 = time.perf_counter()
                hp, lam = predicted_limit(pre, integ, end_s)
                lo, hi = measured_limit(pre, integ, 0.5 * hp, 2.0 * hp, ref=ref, end_s=end_s)
                checks = []
                for mult in (1.05, 10.0, 100.0):
                    h = hi * mult
                    ok_e, err_e = follows(pre, integ, h, ref, end_s=end_s)
                    ok_r, err_r = follows(pre, "ros2", h, ref, end_s=end_s)
                    expl = "follows" if ok_e else ("overflows" if not math.isfinite(err_e) else f"off by {err_e:.3g}°")
                    ros = (f"bounded, max dθ {err_r:.2g}°" if math.isfinite(err_r) and err_r < 90 else
                           f"UNSTABLE ({err_r:.3g}°)")
                    checks.append(f"h = {1e3 * h:.3g} ms: {integ} {expl}; ros2 {ros}")
                rows.append(LimitRow(preset=p, finger="nominal" if f == 1.0 else f"E x {f:g}", integrator=integ,
                                     predicted_h_ms=1e3 * hp, stiffest_eigenvalue=lam,
                                     measured_stable_h_ms=1e3 * lo, measured_unstable_h_ms=1e3 * hi,
                                     ros2_checks="; ".join(checks)))
                log(f"[limits] {p} {rows[-1].finger} {integ}: predicted {1e3 * hp:.4g} ms, measured "
                    f"{1e3 * lo:.4g}-{1e3 * hi:.4g} ms ({time.perf_counter() - t0:.1f} s)")
    return rows


# ------------------------------------------------------------------ report
def markdown_stress(results: Sequence[StressResult]) -> str:
    lines = ["| scenario | envs x steps | finite | ξ range | min T − T_amb K | max T °C | angle margin left deg "
             "(lo / hi) | energy residual (rel.) | wall s | ok |",
             "|---|---:|:---:|---|---:|---:|---|---:|---:|:---:|"]
    for r in results:
        lines.append(f"| {r.name} | {r.n_envs} x {r.n_steps} | {'yes' if r.finite else f'NO (step {r.failed_step})'} "
                     f"| [{r.xi_min:.3g}, {r.xi_max:.3g}] | {r.T_min_minus_amb_K:.3g} | {r.T_max_K - 273.15:,.0f} | "
                     f"{r.theta_min_deg:.3g} / {r.theta_max_deg:.3g} | {r.energy_rel:.2e} ({r.energy_check}) | "
                     f"{r.wall_s:.1f} | {'yes' if r.ok else '**NO**'} |")
    return "\n".join(lines)


def markdown_limits(rows: Sequence[LimitRow]) -> str:
    lines = ["| preset | finger | scheme | stiffest λ (1/s) | predicted h_max ms | measured h_max ms (follows / "
             "leaves the 1° tube) | beyond the limit (h = 1.05x, 10x, 100x): explicit scheme; ROS2 |",
             "|---|---|---|---:|---:|---|---|"]
    for r in rows:
        lam = r.stiffest_eigenvalue
        lines.append(f"| {r.preset} | {r.finger} | {r.integrator} | {lam.real:.4g}{lam.imag:+.3g}j | "
                     f"{r.predicted_h_ms:.4g} | {r.measured_stable_h_ms:.4g} / {r.measured_unstable_h_ms:.4g} | "
                     f"{r.ros2_checks} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = _Parser(prog="sma-grip bench stability",
                                 description="numerical stress tests and explicit-scheme stability limits")
    ap.add_argument("--quick", action="store_true", help="10x smaller batches, nominal fingers' limits only")
    ap.add_argument("--out", default="runs/bench", help="output directory")
    ap.add_argument("--no-limits", action="store_true", help="skip the explicit-scheme limit search")
    ap.add_argument("--only", default="", metavar="TEXT", help="run only the stress scenarios whose name contains TEXT "
                    "(e.g. 'extreme')")
    args = ap.parse_args(argv)
    out = Outputs.check_dir(args.out, "--out")   # before the work; the files are written at the end, or none
    t0 = time.perf_counter()
    results = []
    for sc in (sc for sc in scenarios(args.quick) if args.only in sc.name):
        r = run_scenario(sc)
        results.append(r)
        print(f"[stress] {sc.name}: {r.env_steps:,} env-steps in {r.wall_s:.1f} s, {'ok' if r.ok else 'FAILED'}"
              f" (min T-Tamb {r.T_min_minus_amb_K:.3g} K, energy rel {r.energy_rel:.2e}, overshoot "
              f"{r.overshoot_deg:.3g} deg)")
    text = ["# Stability benchmark", "", "## Stress runs", "", markdown_stress(results), ""]
    lim: list[LimitRow] = []
    if not args.no_limits:
        lim = limits(stiff=(1.0,) if args.quick else (1.0, 100.0))
        text += ["## Explicit-scheme stability limits", "", markdown_limits(lim), ""]
    with Outputs() as o:
        write_csv([r.flat() for r in results], o.path(out / "stability.csv"))
        if lim:
            write_csv([r.flat() for r in lim], o.path(out / "stability_limits.csv"))
        o.write_text(out / "stability.md", "\n".join(text) + "\n")
    n_bad = sum(not r.ok for r in results)
    print(f"{len(results)} stress runs, {n_bad} failed; wrote {out / 'stability.csv'}, {out / 'stability.md'}"
          + (f", {out / 'stability_limits.csv'}" if lim else "") + f" in {time.perf_counter() - t0:.0f} s")
    return 1 if n_bad else 0


if __name__ == "__main__":
    sys.exit(main())
