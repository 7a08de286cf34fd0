"""The coupled SMA–finger system: state, model, and one control step (docs/model.md §1.1, §5.1).

    current i -> thermal (T) -> kinetics (xi) -> coil force F(delta, xi) -> tendon -> finger (theta)
                       ^-- stress shift (F) --'  ^-- delta = delta0 - Delta(theta) - F / k_t --'

The equations live in :mod:`sma_grip_env.physics` as compiled scalar functions (the
thermal sub-step in ``thermal``, the force law in ``tendon``, the finger ODE in
``dynamics``); this module couples them. :func:`step` advances a whole batch in one
compiled call (:func:`_step_kernel`), so the single env (batch of one), the vector env and
the CLI run one implementation.

A *scene* (:mod:`sma_grip_env.scenes`) selects fidelity (what is integrated, with which
method and sub-step); a :class:`Model` is the bundle compiled once from
:class:`ModelParams` and a scene. The names of those modules that the rest of the package
uses (``Scene``, ``SCENES``, ``ForceK``, ``tendon_1``, ``finger_rhs``, ...) are re-exported
here.

Time stepping over one control step ``dt`` at constant current (operator splitting in
lock-step sub-steps of length h <= scene.substep_s):

1. thermal: exact closed form when R, h are constant and there is no latent heat
   (``thesis``), else the trapezoidal enthalpy step; the hysteretic kinetics update xi
   at every sub-step (T is monotone at constant current, so this is exact for the play
   operator);
2. finger: one step of the scene's integrator (ROS2 by default) on
   y = (q, q', [theta_v]) with xi varying linearly over the sub-step, or, in the
   quasi-static scene, the static equilibrium at the new xi.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from .integrators import Integrator, ros2_step_from_stage_into, ros2_step_w_into, step_by_method
from .params.base import ParameterError
from .params.presets import ModelParams
from .physics import finger as fg
from .physics import kinetics as kn
from .physics import tendon as td
from .physics import thermal
from .physics._jit import borrowed, entry_point, njit, njit_inline
from .physics.dynamics import finger_dfdt, finger_jac, finger_rhs, finger_rhs_into, finger_stage_w_from_into, \
    finger_stage_w_into, finger_w_factor, finger_w_solve
from .physics.tendon import ForceK, tendon_1, tendon_force_1, tendon_force_of_excursion_1
from .scenes import SCENES, Scene, get_scene

__all__ = [
    "SCENES", "Scene", "get_scene", "State", "ForceK", "Model", "build_model", "with_parameter_sets",
    "tendon_1", "tendon_force_1", "tendon_force_of_excursion_1", "tendon", "tendon_force",
    "finger_rhs", "finger_jac", "finger_dfdt", "finger_step", "finger_step_into", "step_env_1", "n_substeps", "step", "step_with_energy",
    "step_with_energy_terms", "equilibrium_theta", "theta_after_holding", "initial_state", "observe",
    "check_finite",
]


class State(NamedTuple):
    """Simulator state; every field has the batch shape (...) plus its own trailing axes."""

    T_K: np.ndarray       # wire temperature (...)
    xi: np.ndarray        # austenite fraction (...)
    q: np.ndarray         # absolute link angles (..., 3), rad
    qd: np.ndarray        # link angular velocities (..., 3), rad/s
    theta_v: np.ndarray   # SLS internal (Maxwell dashpot) joint angles (..., 3), rad


class Model(NamedTuple):
    """Bundle compiled from ModelParams and a Scene (see :func:`build_model`)."""

    params: ModelParams
    scene: Scene
    finger: fg.FingerModel
    thermal: thermal.ThermalK   # arrays over parameter sets (length 1, or one per env)
    kinetics: thermal.KineticsK
    force: ForceK
    linear_thermal: bool
    relax: bool

    @property
    def delta0_m(self) -> float:
        return self.force.delta0_m


def build_model(params: ModelParams, scene: str | Scene = "full") -> Model:
    """Compile params for the hot path. Pure; call once per preset and scene."""
    sc = get_scene(scene)
    fp = params.finger if sc.flexure_relaxation else dataclasses.replace(params.finger, relax_stiffness_ratio=0.0)
    fm = fg.build_finger_model(fp, gravity=sc.gravity)
    c = params.coil
    force = td.force_k(params.force, c)
    for xi in (0.0, 1.0):
        theta, ok = _equilibrium_status(xi, np.zeros(3), fg.scalar_model(fm), force)
        if not ok or not np.all(np.abs(theta) < 2 * math.pi):
            raise ParameterError(f"the finger has no static equilibrium with the wire at xi = {xi:g} (tendon force "
                                 "and gravity against the flexures: the preset cannot hold a pose)")
    th, kin, linear = thermal_blocks(c, params.thermal, params.kinetics, sc)
    return Model(params=params, scene=sc, finger=fm, thermal=th, kinetics=kin, force=force, linear_thermal=linear,
                 relax=bool(np.any(fm.K_relax_Nm_per_rad > 0)))


def thermal_blocks(coil, thermal_params, kinetics_params, scene: Scene,
                   n: int = 1) -> tuple[thermal.ThermalK, thermal.KineticsK, bool]:
    """The kernel's thermal and kinetics blocks of n identical wires and whether the closed-form
    thermal step is exact, for a scene (without latent heat when the scene has none): the one
    place the parameters become the kernel's (build_model, randomized resets)."""
    latent = scene.latent_heat
    return (thermal.thermal_k(coil, thermal_params, n, latent), thermal.kinetics_k(kinetics_params, n, coil),
            thermal.is_linear(thermal_params, latent))


def same_mechanics(a: ModelParams, b: ModelParams) -> bool:
    """The same finger, coil and force law (identity first: a randomized draw shares them)."""
    return all(x is y or x == y for x, y in ((a.finger, b.finger), (a.coil, b.coil), (a.force, b.force)))


def with_thermal_params(model: Model, params: ModelParams) -> Model:
    """``build_model(params, model.scene)`` for params that differ from the model's only in
    the thermal and kinetics blocks (domain randomization): the finger, the force law and
    the static-equilibrium checks are reused, the thermal parts rebuilt as build_model does."""
    old = model.params
    if not same_mechanics(params, old):
        raise ValueError("with_thermal_params: only thermal and kinetics parameters may differ")
    th, kin, linear = thermal_blocks(params.coil, params.thermal, params.kinetics, model.scene)
    return model._replace(params=params, thermal=th, kinetics=kin, linear_thermal=linear)


@njit
def _equilibrium_status(xi, theta0, fm, fo):
    return fg.static_equilibrium_status_1(tendon_force_of_excursion_1, (xi, fo), theta0, fm)


def with_parameter_sets(model: Model, presets_params: list[ModelParams]) -> Model:
    """The model with one thermal/kinetics parameter set per env (domain randomization).

    Only thermal and kinetics parameters may differ between envs (the finger and the force
    law are shared); each set was validated when its ModelParams was built.
    """
    blocks = [thermal_blocks(p.coil, p.thermal, p.kinetics, model.scene) for p in presets_params]
    return model._replace(thermal=thermal.stack_k([b[0] for b in blocks]),
                          kinetics=thermal.stack_k([b[1] for b in blocks]))


# ------------------------------------------------------------------ the step kernel
XI_SPLIT = 0.1
"""Largest change of the austenite fraction over one finger step: a sub-step whose xi changes
more (a wire heated by several amperes through its transformation band within milliseconds)
is integrated as ceil(|dxi| / XI_SPLIT) finger steps. ROS2 at 5 ms diverged on a 0.47 jump
with the finger moving fast; nominal runs change xi by < 0.035 per 5 ms and never split."""


@njit
def finger_step(method, t, y, h, args, tendon=None):
    """One finger step of the integrator ``method`` over the finger ODE (docs/model.md §5.1):
    the new state as a fresh array (:func:`finger_step_into` on a copy of ``y``).

    Not inlined: its callers (:func:`_hold_xi_kernel`, the calibration's stage drive and the
    stability bench's xi-driven finger) share one compiled copy of the four integrators."""
    out = y.copy()
    finger_step_into(method, t, out, h, args, np.empty((4, y.shape[0])), tendon)
    return out


@njit
def finger_step_into(method, t, y, h, args, work, tendon=None):
    """One finger step in place, y <- y+, with ``work`` a (4, len(y)) scratch array (the env
    step's sub-steps share one). ROS2 takes its first stage's right-hand side, block Jacobian
    and f_t from one evaluation of the shared terms (:func:`physics.dynamics.finger_stage_w_into`:
    the tendon force, M(q), the stops and the Maxwell branches once) and solves W = I - g h J by
    the finger's block elimination to 3x3 (:func:`physics.dynamics.finger_w_factor`,
    docs/model.md §5.3), allocating nothing (:func:`sma_grip_env.integrators.ros2_step_w_into`).
    ``tendon``: :func:`tendon_1` at (t, y) with xi = xi_a (``args[0]``), when the caller has it
    (the stress shift's, in :func:`step_env_1`): the first stage then takes it instead of solving
    for it again (:func:`physics.dynamics.finger_stage_w_from_into`; the same numbers). The other
    methods copy their result in."""
    if method == Integrator.ros2:
        if tendon is None:
            ros2_step_w_into(finger_stage_w_into, finger_w_factor, finger_w_solve, finger_rhs_into, t, y, h, args, work)
        else:
            Jop = finger_stage_w_from_into(work[0], work[1], t, y, *args, tendon)
            ros2_step_from_stage_into(Jop, finger_w_factor, finger_w_solve, finger_rhs_into, t, y, h, args, work)
        return
    y[:] = step_by_method(method, finger_rhs, finger_jac, finger_dfdt, t, y, h, args)


@njit_inline
def thermal_substep_1(Te, xe, i, h, y, p, th, kin, fm, fo, linear):
    """The thermal half of sub-step of :func:`step_env_1`: the stress shift of the transformation
    temperatures from the tendon force at the sub-step's start (docs/model.md §3.2; frozen over
    the sub-step, like the splitting), then :func:`physics.thermal.substep_1`. Returns (T, xi,
    joule, convected, shift, Fr): whether the preset shifts, and then the tendon force and its
    slopes (:func:`tendon_1`) at (y, xe) — the same point as ROS2's first stage, which takes
    them over."""
    shift, Fr, sA, sM = stress_shift_1(y, xe, p, kin, fm, fo)
    T1, x1, dJ, dC, _ = thermal.substep_1(th, kin, p, Te, xe, i, h, sA, sM, linear)
    return T1, x1, dJ, dC, shift, Fr


@njit_inline
def stress_shift_1(y, xe, p, kin, fm, fo):
    """The stress shift of :func:`thermal_substep_1`: (shift, Fr, sA, sM), whether the preset
    shifts, the tendon force and slopes at (y, xe) then (zeros if not), and the shifts (K) of
    As, Af and of Ms, Mf."""
    if not shifts_1(kin, p):
        return stress_shift_from_1(kin, p, False, (0.0, 0.0, 0.0, 0.0))
    return stress_shift_from_1(kin, p, True, tendon_1(fg.excursion_1(y[0], y[1] - y[0], y[2] - y[1], fm.r_m), xe,
                                                      fo))


@njit_inline
def shifts_1(kin, p):
    """Whether parameter set ``p`` shifts the transformation temperatures with the force."""
    return kin.stress_shift_M_K_per_N[p] > 0.0 or kin.stress_shift_A_K_per_N[p] > 0.0


@njit_inline
def stress_shift_from_1(kin, p, shift, Fr):
    """:func:`stress_shift_1` from the tendon force and slopes ``Fr`` (zeros unless ``shift``)."""
    F = Fr[0] if shift else 0.0
    return shift, Fr if shift else (0.0, 0.0, 0.0, 0.0), kin.stress_shift_A_K_per_N[p] * F, \
        kin.stress_shift_M_K_per_N[p] * F


@njit_inline
def finger_substep_1(method, k, h, y, xe, x1, fm, fo, coriolis, relax, work, shift, Fr):
    """The finger half of sub-step ``k`` of :func:`step_env_1`, y advanced in place with xi
    going from ``xe`` to ``x1``: one step of ``method`` (taking the tendon force ``Fr`` at its
    start when ``shift``), or, if xi changes by more than :data:`XI_SPLIT`, m steps with xi
    linear across them (docs/model.md §5.1)."""
    m = 1 if abs(x1 - xe) <= XI_SPLIT else int(math.ceil(abs(x1 - xe) / XI_SPLIT))
    if m == 1 and shift:
        finger_step_into(method, k * h, y, h, (xe, x1, k * h, h, fm, fo, coriolis, relax), work, Fr)
    elif m == 1:
        finger_step_into(method, k * h, y, h, (xe, x1, k * h, h, fm, fo, coriolis, relax), work)
    else:  # the wire transformed fast: m finger steps, xi linear across them
        hs = h / m
        for j in range(m):
            ta = k * h + j * hs
            finger_step_into(method, ta, y, hs, (xe + (x1 - xe) * j / m, xe + (x1 - xe) * (j + 1) / m, ta,
                                                 hs, fm, fo, coriolis, relax), work)


@njit
def step_env_1(Te, xe, y, i, dt, n_sub, p, th, kin, fm, fo, dynamic, method, coriolis, relax, linear):
    """One env over one control step at current i: returns (T, xi, y, joule, convected) with
    the finger state y = (q, q', [theta_v]) (``y`` itself, advanced in place), joule = sum_k
    i^2 R(xi_k) h and the heat convected and radiated by the enthalpy sub-steps (0 on the
    closed-form path). The finger's sub-steps share one scratch array (:func:`finger_step_into`)."""
    h = dt / n_sub
    scratch = np.empty((4, y.shape[0]))
    work = borrowed(scratch)  # (scratch is used again after the sub-steps: it lives until then)
    J = 0.0
    Cv = 0.0
    for k in range(n_sub):
        T1, x1, dJ, dC, shift, Fr = thermal_substep_1(Te, xe, i, h, y, p, th, kin, fm, fo, linear)
        J += dJ
        Cv += dC
        if dynamic:
            finger_substep_1(method, k, h, y, xe, x1, fm, fo, coriolis, relax, work, shift, Fr)
        Te = T1
        xe = x1
    scratch[0, 0] = 0.0  # (the last use of the array that owns work)
    if not dynamic:
        th0 = np.array([y[0], y[1] - y[0], y[2] - y[1]])
        theta, ok = _equilibrium_status(xe, th0, fm, fo)
        if not ok:
            theta[:] = np.nan  # reported as a non-finite state
        y[0] = theta[0]
        y[1] = theta[0] + theta[1]
        y[2] = y[1] + theta[2]
        y[3:6] = 0.0
    return Te, xe, y, J, Cv


@njit
def _step_kernel(T, xi, Y, current, dt, n_sub, th, kin, fm, fo, dynamic, method, coriolis, relax, linear, joule,
                 convected):
    """Advance every env of the batch by one control step (in place); joule[e] gets the
    electrical energy sum_k i^2 R(xi_k) h of the step, convected[e] the heat the enthalpy
    sub-steps lost to the air (see :func:`step_env_1`)."""
    per_env = th.T_amb_K.shape[0] > 1
    fs = fg.scalar_model(fm)
    for e in range(T.shape[0]):
        T[e], xi[e], Y[e], joule[e], convected[e] = step_env_1(
            T[e], xi[e], Y[e].copy(), current[e], dt, n_sub, e if per_env else 0, th, kin, fs, fo, dynamic, method,
            coriolis, relax, linear)


def n_substeps(dt_s: float, model: Model) -> int:
    return max(1, math.ceil(dt_s / model.scene.substep_s - 1e-9))


def _pack(state: State, model: Model, B: int) -> np.ndarray:
    parts = [state.q.reshape(B, 3), state.qd.reshape(B, 3)]
    if model.relax:
        parts.append(state.theta_v.reshape(B, 3))
    return np.ascontiguousarray(np.concatenate(parts, axis=-1), dtype=float)


_DIRECT: dict[int, tuple[Model, Any]] = {}


def _step_kernel_for(model: Model, args: tuple) -> Any:
    """:func:`_step_kernel`'s compiled entry point for ``model``: numba's per-call typing of the
    model's NamedTuples of arrays costs ~1.5 ms, 30x the step itself. Every other argument of
    :func:`step_with_energy_terms` is a fresh writeable C-contiguous float64 array or a
    scalar of fixed type, so the model decides the signature: the entry point is looked up
    once per model object (the same machine code the dispatcher would call)."""
    hit = _DIRECT.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    entry = entry_point(_step_kernel, args)
    if len(_DIRECT) >= 64:
        _DIRECT.clear()
    _DIRECT[id(model)] = (model, entry)
    return entry


def step_with_energy_terms(state: State, current_A, dt_s: float, model: Model) -> tuple[State, np.ndarray, np.ndarray]:
    """Advance by one control step at constant current; returns (state, joule_J,
    convected_J): the electrical energy of the step and the heat its enthalpy sub-steps
    convected and radiated (0 where the closed form steps the temperature)."""
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"dt must be finite and > 0, got {dt_s!r}")
    if not np.all(np.isfinite(current_A)):
        raise ParameterError("current must be finite")
    shape = np.shape(state.T_K)
    B = int(np.prod(shape)) if shape else 1
    T = np.array(state.T_K, dtype=float).reshape(B)
    xi = np.array(state.xi, dtype=float).reshape(B)
    Y = _pack(state, model, B)
    cur = np.array(np.broadcast_to(np.asarray(current_A, dtype=float), shape).reshape(B), dtype=float)
    joule = np.empty(B)
    conv = np.empty(B)
    sc = model.scene
    args = (T, xi, Y, cur, float(dt_s), n_substeps(dt_s, model), model.thermal, model.kinetics, model.finger,
            model.force, sc.finger_dynamics, Integrator[sc.integrator], sc.coriolis, model.relax, model.linear_thermal,
            joule, conv)
    _step_kernel_for(model, args)(*args)
    q = Y[:, 0:3]
    thv = Y[:, 6:9] if model.relax else fg.theta_from_q(q)
    new = State(T_K=T.reshape(shape), xi=xi.reshape(shape), q=q.reshape(shape + (3,)),
                qd=Y[:, 3:6].reshape(shape + (3,)), theta_v=thv.reshape(shape + (3,)))
    return new, joule.reshape(shape), conv.reshape(shape)


def step_with_energy(state: State, current_A, dt_s: float, model: Model) -> tuple[State, np.ndarray]:
    """Advance by one control step at constant current; returns (state, joule_J)."""
    new, joule, _ = step_with_energy_terms(state, current_A, dt_s, model)
    return new, joule


def step(state: State, current_A, dt_s: float, model: Model) -> State:
    """Advance the coupled system by one control step at constant current (pure)."""
    return step_with_energy(state, current_A, dt_s, model)[0]


# ------------------------------------------------------------------ array helpers
def tendon(excursion_m, xi, model: Model):
    """Array form of :func:`tendon_1` on the model's force law: (F, coil stretch delta) for
    tendon excursions."""
    return td.tendon(excursion_m, xi, model.force)


def tendon_force(delta_m, xi, model: Model):
    """Array form of :func:`tendon_force_1` on the model's force law (the coil's law at a
    given coil stretch): (F, dF/d(delta))."""
    return td.tendon_force(delta_m, xi, model.force)


@njit
def _equilibrium_many(xi, theta0, fm, fo):
    out = np.empty_like(theta0)
    for e in range(xi.shape[0]):
        out[e] = fg.static_equilibrium_1(tendon_force_of_excursion_1, (xi[e], fo), theta0[e], fm)
    return out


def equilibrium_theta(xi, model: Model, theta0=None):
    """Static equilibrium joint angles at austenite fraction xi (any batch shape)."""
    xi = np.asarray(xi, dtype=float)
    guess = np.zeros(xi.shape + (3,)) if theta0 is None else np.broadcast_to(theta0, xi.shape + (3,))
    out = _equilibrium_many(np.ascontiguousarray(xi.reshape(-1)), np.ascontiguousarray(guess.reshape(-1, 3)),
                            model.finger, model.force)
    return out.reshape(xi.shape + (3,))


@njit
def _hold_xi_kernel(y, xi, n, h, method, fm, fo, coriolis, relax):
    fs = fg.scalar_model(fm)
    for k in range(n):
        y = finger_step(method, k * h, y, h, (xi, xi, k * h, h, fs, fo, coriolis, relax))
    return y


def theta_after_holding(xi: float, duration_s: float, model: Model, state: State | None = None) -> np.ndarray:
    """Joint angles (3,) after holding the austenite fraction at ``xi`` for ``duration_s``
    from ``state`` (default: at rest in the cold equilibrium), with the scene's finger
    integrator. With elastic flexures this tends to :func:`equilibrium_theta`; with the
    hysteretic (Eyring SLS) flexures the finger creeps toward it only logarithmically.
    A quasi-static scene returns the static equilibrium."""
    if not (math.isfinite(duration_s) and duration_s >= 0):
        raise ParameterError(f"duration must be finite and >= 0, got {duration_s!r}")
    sc = model.scene
    if not sc.finger_dynamics:
        return equilibrium_theta(float(xi), model)
    st = initial_state(model, (1,), xi=0.0) if state is None else state
    y = _pack(st, model, 1)[0]
    n = max(1, math.ceil(duration_s / sc.substep_s - 1e-9))
    y = _hold_xi_kernel(y, float(xi), n, duration_s / n, Integrator[sc.integrator], model.finger, model.force,
                        sc.coriolis, model.relax)
    if not np.all(np.isfinite(y)):
        raise FloatingPointError("non-finite finger state while holding xi")
    return fg.theta_from_q(y[0:3])


def initial_state(model: Model, batch_shape=(), T_K=None, xi=None) -> State:
    """At rest in static equilibrium (gravity, tendon) at temperature T (default ambient).

    Without ``xi``, the wire is taken as heated up to T from cold: xi on the heating curve.
    """
    T_amb = model.thermal.T_amb_K if model.thermal.T_amb_K.shape[0] > 1 else model.thermal.T_amb_K[0]
    T = np.array(np.broadcast_to(T_amb if T_K is None else T_K, batch_shape), dtype=float)
    if xi is None:
        kin = model.kinetics
        As, Af = (kin.As_K, kin.Af_K) if kin.As_K.shape[0] > 1 else (kin.As_K[0], kin.Af_K[0])
        xi = kn.cosine_curve(T, As, Af)
    xi = np.array(np.broadcast_to(np.asarray(xi, dtype=float), batch_shape), dtype=float)
    theta = equilibrium_theta(xi, model)
    q = fg.q_from_theta(theta)
    return State(T_K=T, xi=xi, q=q, qd=np.zeros_like(q), theta_v=theta.copy())


def observe(state: State, model: Model, tip: bool = False) -> dict[str, np.ndarray]:
    """Derived outputs: theta, tendon excursion, coil stretch, tendon force (+ tip pose)."""
    theta = fg.theta_from_q(state.q)
    excursion = fg.tendon_excursion(theta, model.finger)
    F, delta = tendon(excursion, state.xi, model)
    out = {"T_K": state.T_K, "xi": state.xi, "theta_rad": theta, "excursion_m": excursion,
           "delta_m": delta, "force_N": F}
    if tip:
        out["tip"] = fg.forward_kinematics(theta, model.finger)
    return out


def check_finite(state: State) -> None:
    """Raise FloatingPointError if any state entry is NaN or inf (never return them silently)."""
    for name, v in zip(State._fields, state):
        if not np.all(np.isfinite(v)):
            raise FloatingPointError(f"simulation produced a non-finite {name}")
