"""The compiled env step: physics, task bookkeeping and observation in one call.

:func:`env_step` advances a batch of envs by one control step — the physics of
:func:`sma_grip_env.system.step_env_1`, the bookkeeping of
:func:`sma_grip_env.envs.task.advance_1` and the observation of
:func:`sma_grip_env.envs.observation.observe_1`, the same compiled functions that the
array APIs (``system.step``, ``task.advance``, ``observation.observe``) call — writing into
preallocated arrays. The single env calls it with a batch of one, the vector env with
the whole batch.

A numba call pays for every argument it unboxes (a NamedTuple of arrays costs as much as
all its arrays), so the parameters reach the kernel flattened into two float arrays
(:func:`pack_shared`: finger, force law, task, scene flags; :func:`pack_env`: one row of
thermal and kinetics parameters per parameter set) and each env's state, book, action and
outputs live in one float row and one int row (:class:`Buffers`), with NamedTuple views for
Python (:func:`views`). :func:`env_step_parallel` is the same step over numba's threads
(the vector env's ``parallel=True``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import system as S
from ..integrators import METHODS
from ..params import KELVIN_OFFSET
from ..physics import finger as fg
from ..physics import thermal
from ..physics._jit import njit, njit_inline, njit_parallel, prange
from . import task as tk
from .observation import N_OBS, N_OBS_MARKOV, force_1, observe_1, observe_markov_1

# ------------------------------------------------------------------ packed layouts
# per-env float row: state (T, xi, q, q', theta_v), the book's float fields, the action,
# then the step's outputs (:data:`task.OUTPUTS`)
X_T, X_XI, X_Q, X_QD, X_THV = 0, 1, 2, 5, 8
N_STATE = 11
X_BOOK = N_STATE
X_ACTION = X_BOOK + len(tk.BOOK_FLOAT)
X_OUT = X_ACTION + 1
N_X = X_OUT + len(tk.OUTPUTS)

# shared parameters: finger, force law, task, flags, then the force table
N_FINGER = sum(n for _, n in fg.FLAT_FIELDS)
P_FORCE = N_FINGER                      # model, delta0, k, delta_max, grid0, dgrid, c_t
P_TASK = P_FORCE + 7
P_FLAGS = P_TASK + len(tk.TaskK._fields)  # n_sub, dynamic, method, coriolis, relax, linear, repeat, markov,
P_TABLE = P_FLAGS + 9                     # release interlock

# per-parameter-set row: ThermalK floats, its two modes, then KineticsK
_TH_FLOATS = tuple(f for f in thermal.ThermalK._fields if f not in ("conv_mode", "res_mode"))
N_ENV_PARAMS = len(_TH_FLOATS) + 2 + len(thermal.KineticsK._fields)

# status codes of env_step / env_step_parallel
OK, BAD_ACTION, NON_FINITE = 0, 1, 2


def pack_shared(task: tk.Task, dt: float | None = None) -> np.ndarray:
    """Flatten the shared parameters of a task (finger, force law, task numbers, scene flags)."""
    m = task.model
    fm, fo, sc = m.finger, m.force, m.scene
    dt = task.config.dt_s if dt is None else dt
    parts = [fg.flatten(fm)]
    parts.append(np.array([fo.model, fo.delta0, fo.k, fo.delta_max, fo.grid0, fo.dgrid, fo.c_t], dtype=float))
    parts.append(np.array(tk.task_k(task, dt), dtype=float))
    cfg = task.config
    parts.append(np.array([S.n_substeps(dt, m), sc.finger_dynamics, METHODS[sc.integrator], sc.coriolis, m.relax,
                           m.linear_thermal, cfg.action_repeat, cfg.markov_observation, cfg.release_interlock],
                          dtype=float))
    parts.append(np.asarray(fo.table, dtype=float))
    return np.ascontiguousarray(np.concatenate(parts))


def pack_env(th: thermal.ThermalK, kin: thermal.KineticsK) -> np.ndarray:
    """(n_sets, N_ENV_PARAMS): one row per thermal/kinetics parameter set of the kernel tuples."""
    n = th.T_amb.shape[0]
    cols = [th[thermal.ThermalK._fields.index(f)] for f in _TH_FLOATS]
    cols += [np.full(n, float(th.conv_mode)), np.full(n, float(th.res_mode))]
    cols += list(kin)
    return np.ascontiguousarray(np.array([np.asarray(c, dtype=float) for c in cols]).T)


@njit
def _unpack(P):
    """Rebuild the shared kernel tuples (FingerModel, ForceK, TaskK) from the packed array (the
    FingerModel in its tuple form, :func:`physics.finger.scalar_model_from_flat`); each env's
    ThermalK / KineticsK come from :func:`_param_row`."""
    fm = fg.scalar_model_from_flat(P, 0)
    f = P_FORCE
    fo = S.ForceK(int(P[f]), P[f + 1], P[f + 2], P[f + 3], P[f + 4], P[f + 5], P[P_TABLE:], P[f + 6])
    t = P_TASK
    tkk = tk.TaskK(P[t], P[t + 1], P[t + 2], P[t + 3], P[t + 4], P[t + 5], P[t + 6], P[t + 7], P[t + 8], P[t + 9],
                   P[t + 10], P[t + 11], P[t + 12], P[t + 13], P[t + 14], P[t + 15], P[t + 16], P[t + 17],
                   P[t + 18], P[t + 19], P[t + 20])
    return fm, fo, tkk


@njit
def _param_row(Pe, p):
    """Env ``p``'s thermal and kinetics parameters as kernel tuples of 1-tuples (indexed with
    0 like the per-env arrays): no arrays to reference-count in the physics calls."""
    r = Pe[p]
    th = thermal.ThermalK((r[0],), (r[1],), (r[2],), (r[3],), (r[4],), (r[5],), (r[6],), (r[7],), (r[8],), (r[9],),
                          (r[10],), int(r[11]), int(r[12]))
    kin = thermal.KineticsK((r[13],), (r[14],), (r[15],), (r[16],), (r[17],), (r[18],))
    return th, kin


@njit
def _excursion(x, r):
    return fg.excursion_1(x[X_Q], x[X_Q + 1] - x[X_Q], x[X_Q + 2] - x[X_Q + 1], r)


@njit_inline
def _env_step_one(e, P, Pe, X, XI, obs, fm, fo, tkk):
    """Env ``e`` of :func:`env_step`; returns :data:`OK` or :data:`NON_FINITE`.

    One env step is ``action_repeat`` physics steps of ``dt_s`` at the same current (fewer if
    the episode ends inside it). Rewards and costs add up over them; the shaping is
    potential-based at the decision level, ``shaping_gamma * phi(end) - phi(start)`` (each
    physics step's bookkeeping pays ``shaping_gamma phi' - phi``; the ``(1 - shaping_gamma)
    phi`` of every inner step is paid back), so the agent's discount applies once per
    decision; a cycle that completes inside the step reports its metrics."""
    g = P_FLAGS
    n_sub = int(P[g])
    dynamic = P[g + 1] > 0.5
    method = int(P[g + 2])
    coriolis = P[g + 3] > 0.5
    relax = P[g + 4] > 0.5
    linear = P[g + 5] > 0.5
    repeat = int(P[g + 6])
    markov = P[g + 7] > 0.5
    interlock = P[g + 8] > 0.5
    ny = 9 if relax else 6
    x = X[e]
    bi = XI[e]
    o = x[X_OUT:]
    cur = tk.current_1(x[X_ACTION], tkk)
    thr, kinr = _param_row(Pe, e if Pe.shape[0] > 1 else 0)
    status = OK
    reward = 0.0
    payback = 0.0
    cost = 0.0
    cycle_done = False
    terminated = False
    truncated = False
    F = 0.0
    T1 = x[X_T]
    xi1 = x[X_XI]
    cur_last = cur
    for k in range(repeat):
        T0 = x[X_T]
        ex_prev = _excursion(x, fm.r)
        cur_last = 0.0 if interlock and not tk.grip_command_1(bi[tk.I_PHASE]) else cur
        T1, xi1, y, joule, _ = S.step_env_1(T0, x[X_XI], x[X_Q:X_Q + ny].copy(), cur_last, tkk.dt_s, n_sub, 0, thr,
                                            kinr, fm, fo, dynamic, method, coriolis, relax, linear)
        x[X_T] = T1
        x[X_XI] = xi1
        for j in range(ny):
            x[X_Q + j] = y[j]
        if not relax:
            x[X_THV] = y[0]
            x[X_THV + 1] = y[1] - y[0]
            x[X_THV + 2] = y[2] - y[1]
        for j in range(N_STATE):
            if not math.isfinite(x[j]):
                status = NON_FINITE
        ex = _excursion(x, fm.r)
        F = S.tendon_1(ex, xi1, fo)[0]
        tk.advance_1(tkk, x[X_BOOK:X_ACTION], bi, ex_prev, T0, ex, F, T1, joule, o)
        reward += o[tk.O_REWARD]
        cost += o[tk.O_COST]
        cycle_done = cycle_done or o[tk.O_CYCLE_DONE] > 0.5
        terminated = o[tk.O_TERMINATED] > 0.5
        truncated = not terminated and bi[tk.I_EP_STEPS] * tkk.dt_s >= tkk.max_episode_s - 1e-9
        if terminated or truncated or status != OK:
            break
        if k < repeat - 1 and tkk.w_shaping_gamma != 1.0:
            # the inner step's phi is paid at gamma = 1: shaping telescopes over the decision
            payback += (1.0 - tkk.w_shaping_gamma) * tk.potential_1(bi[tk.I_PHASE], bi[tk.I_CYCLE], ex, T1, tkk)
    if repeat > 1:
        x[X_BOOK + tk.B_EP_RETURN] += payback
        o[tk.O_REWARD] = reward + payback
        o[tk.O_COST] = cost
        o[tk.O_CYCLE_DONE] = 1.0 if cycle_done else 0.0
    o[tk.O_TRUNCATED] = 1.0 if truncated else 0.0
    o[tk.O_CURRENT] = cur_last
    o[tk.O_TEMPERATURE_C] = T1 - KELVIN_OFFSET
    observe_1(T1, xi1, x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_QD], x[X_QD + 1], x[X_QD + 2], bi[tk.I_PHASE],
              x[X_BOOK + tk.B_T_PHASE], tkk, fm, F, obs[e])
    if markov:
        observe_markov_1(x[X_THV], x[X_THV + 1], x[X_THV + 2], bi[tk.I_CYCLE], bi[tk.I_EP_STEPS], tkk, obs[e])
    return status


@njit
def _actions_finite(X):
    for e in range(X.shape[0]):
        if not math.isfinite(X[e, X_ACTION]):
            return False
    return True


@njit
def env_step(P, Pe, X, XI, obs):
    """Advance every env of the batch by one control step, in place.

    ``X`` (B, N_X) / ``XI`` (B, 3): state, book, action and output rows (the action in
    [-1, 1], clipped, at :data:`X_ACTION`); writes the outputs (:data:`task.OUTPUTS`, at
    :data:`X_OUT`) and ``obs`` (B, N_OBS) float32. Every argument is one array to unbox
    per call, so the action and the outputs share the float row.
    Returns :data:`OK`; :data:`BAD_ACTION` (nothing advanced) if an action is not finite;
    :data:`NON_FINITE` if the simulation produced a non-finite state.
    """
    if not _actions_finite(X):
        return BAD_ACTION
    fm, fo, tkk = _unpack(P)
    status = OK
    for e in range(X.shape[0]):
        if _env_step_one(e, P, Pe, X, XI, obs, fm, fo, tkk) != OK:
            status = NON_FINITE
    return status


@njit
def _env_step_at(e, P, Pe, X, XI, obs):
    fm, fo, tkk = _unpack(P)
    return _env_step_one(e, P, Pe, X, XI, obs, fm, fo, tkk)


@njit_parallel
def env_step_parallel(P, Pe, X, XI, obs):
    """:func:`env_step` with the envs spread over numba's threads (``prange``): the same
    per-env function on independent envs, so the same results. Nothing on this path raises
    (an exception on a worker thread would be lost): a failed solve is a non-finite state,
    :data:`NON_FINITE`. (Each env unpacks the parameters itself: numba's parfor lowering
    fails on the parameter tuples captured by the loop body.)"""
    if not _actions_finite(X):
        return BAD_ACTION
    n_bad = 0
    for e in prange(X.shape[0]):
        if _env_step_at(np.int64(e), P, Pe, X, XI, obs) != OK:
            n_bad += 1
    return NON_FINITE if n_bad > 0 else OK


@njit
def env_observe(P, Pe, X, XI, idx, obs):
    """The observation of envs ``idx`` (after a reset) into ``obs[idx]``."""
    fm, fo, tkk = _unpack(P)
    for e in idx:
        x = X[e]
        observe_1(x[X_T], x[X_XI], x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_QD], x[X_QD + 1], x[X_QD + 2],
                  XI[e, tk.I_PHASE], x[X_BOOK + tk.B_T_PHASE], tkk, fm,
                  force_1(x[X_XI], x[X_Q], x[X_Q + 1], x[X_Q + 2], fm, fo), obs[e])
        if P[P_FLAGS + 7] > 0.5:
            observe_markov_1(x[X_THV], x[X_THV + 1], x[X_THV + 2], XI[e, tk.I_CYCLE], XI[e, tk.I_EP_STEPS], tkk,
                             obs[e])


class Buffers(NamedTuple):
    """The preallocated arrays of a batch of envs (:func:`views` gives State / Book views)."""

    X: np.ndarray        # (B, N_X) float: state, book floats, action, outputs
    XI: np.ndarray       # (B, 3) int: book ints
    action: np.ndarray   # (B,) float, a view of X[:, X_ACTION]
    obs: np.ndarray      # (B, N_OBS) float32
    out: np.ndarray      # (B, len(task.OUTPUTS)) float, a view of X[:, X_OUT:]

    def __reduce__(self):  # pickle X once and rebuild the views
        return _buffers, (self.X, self.XI, self.obs)


def _buffers(X: np.ndarray, XI: np.ndarray, obs: np.ndarray) -> Buffers:
    return Buffers(X, XI, X[:, X_ACTION], obs, X[:, X_OUT:])


def new_buffers(B: int, markov: bool = False) -> Buffers:
    X = np.zeros((B, N_X))
    X[:, X_OUT:] = np.nan
    return _buffers(X, np.zeros((B, len(tk.BOOK_INT)), dtype=np.int64),
                    np.zeros((B, N_OBS_MARKOV if markov else N_OBS), dtype=np.float32))


def views(buf: Buffers) -> tuple[S.State, tk.Book]:
    """State and Book whose fields are views into the buffers (they follow every step)."""
    X = buf.X
    state = S.State(T_K=X[:, X_T], xi=X[:, X_XI], q=X[:, X_Q:X_Q + 3], qd=X[:, X_QD:X_QD + 3],
                    theta_v=X[:, X_THV:X_THV + 3])
    return state, tk.book_views(X[:, X_BOOK:X_ACTION], buf.XI)


def put_envs(buf: Buffers, idx, state: S.State) -> None:
    """Write a fresh state (batch len(idx)) and a new book into envs ``idx``."""
    st = views(buf)[0]
    for name in S.State._fields:
        getattr(st, name)[idx] = np.asarray(getattr(state, name), dtype=float).reshape(getattr(st, name)[idx].shape)
    bf, bi = tk.book_rows(tk.new_book(len(idx), np.asarray(state.T_K, dtype=float).reshape(-1)))
    buf.X[idx, X_BOOK:X_ACTION] = bf
    buf.XI[idx] = bi


def non_finite_error() -> FloatingPointError:
    return FloatingPointError("simulation produced a non-finite state (T_K, xi, q, qd or theta_v)")


def real_actions(action, n: int) -> np.ndarray:
    """``action`` as ``n`` floats; ValueError for anything but real numbers (strings, complex
    numbers, bools, None and other objects are not actions: numpy would parse ``"-1"`` and
    drop an imaginary part silently)."""
    a = np.asarray(action)
    if a.dtype.kind not in "fiu":
        raise ValueError(f"action must be real numbers, got {action!r} (dtype {a.dtype})")
    if a.size != n:
        raise ValueError(f"expected {n} action value(s), got shape {np.shape(action)}")
    return a.astype(float).reshape(n)
