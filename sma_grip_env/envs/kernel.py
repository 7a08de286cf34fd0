"""The compiled env step: physics, task bookkeeping and observation in one call.

:func:`env_step` advances a batch of envs by one control step — the physics of
:func:`sma_grip_env.system.step_env_1`, the bookkeeping of
:func:`sma_grip_env.envs.task.advance_1` and the observation of
:func:`sma_grip_env.envs.observation.observe_1`, the same compiled functions that the
array APIs (``system.step``, ``task.advance``, ``observation.observe``) call — writing into
preallocated arrays. The single env calls it with a batch of one, the vector env with
the whole batch.

A numba call pays for every argument it unboxes (a NamedTuple of arrays costs as much as
all its arrays), so the parameters reach the kernel in two float arrays laid out by the
blocks' own field lists (:mod:`sma_grip_env.physics.layout`): :data:`SHARED`
(:func:`pack_shared`: the FingerModel, ForceK, TaskK and StepK blocks, then the force table)
and :data:`ENV` (:func:`pack_env`: one row per ThermalK / KineticsK field, one column per
parameter set). The kernel reads them back by the generated, compiled
:func:`_shared_params` / :func:`_env_params` into the same NamedTuples, with the same field
names. Each env's state, book, action and outputs live in one float row and one int row
(:class:`Buffers`), with NamedTuple views for Python (:func:`views`). :func:`env_step_parallel` is the same step over numba's threads
(the vector env's ``parallel=True``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import system as S
from ..integrators import Integrator
from ..params import KELVIN_OFFSET
from ..physics import finger as fg
from ..physics import thermal
from ..physics._jit import borrowed, njit, njit_inline, njit_parallel, prange
from ..physics.layout import Columns, Flat
from . import task as tk
from .observation import N_OBS, N_OBS_MARKOV, force_1, observe_1, observe_markov_1

# ------------------------------------------------------------------ packed layouts
# per-env float row: the state (the fields of system.State, theta_v last), the book's float
# fields, the action, then the step's outputs (:data:`task.OUTPUTS`)
STATE_SIZES = {"T_K": 1, "xi": 1, "q": 3, "qd": 3, "theta_v": 3}
assert tuple(STATE_SIZES) == S.State._fields
_STATE_AT = dict(zip(STATE_SIZES, np.cumsum([0, *STATE_SIZES.values()])[:-1].tolist()))
X_T, X_XI, X_Q, X_QD, X_THV = (_STATE_AT[f] for f in S.State._fields)
N_STATE = sum(STATE_SIZES.values())
X_BOOK = N_STATE
X_ACTION = X_BOOK + len(tk.BOOK_FLOAT)
X_OUT = X_ACTION + 1
N_X = X_OUT + len(tk.OUTPUTS)



class StepK(NamedTuple):
    """How the kernel steps: the scene's and the task's switches (shared by all envs)."""

    n_substeps: int              # physics sub-steps per dt_s (:func:`system.n_substeps`)
    finger_dynamics: bool        # integrate the finger (False: quasi-static equilibrium)
    integrator: Integrator
    coriolis: bool
    relaxation: bool             # the flexures' Maxwell state theta_v is integrated (Model.relax)
    linear_thermal: bool         # the closed-form thermal step is exact (Model.linear_thermal)
    action_repeat: int
    markov_observation: bool
    release_interlock: bool


SHARED = Flat(fg.FingerModel, S.ForceK, tk.TaskK, StepK)
"""The shared parameters as one float vector: finger, force law, task numbers, step switches,
then the force law's table (:func:`pack_shared`; read in the kernel by :func:`_shared_params`)."""
ENV = Columns(thermal.ThermalK, thermal.KineticsK)
"""The per-parameter-set parameters as a (fields, sets) matrix, one row per field of ThermalK
then KineticsK (:func:`pack_env`; each env's set read by :func:`_env_params`, the whole
matrix as rows over the sets by :func:`env_param_rows`)."""
N_ENV_PARAMS = ENV.n_rows

_shared_params = SHARED.compiled_unpack("_shared_params", __name__)
_env_params = ENV.compiled_set("_env_params", __name__)
env_param_rows = ENV.compiled_rows("env_param_rows", __name__)

# status codes of env_step / env_step_parallel
OK, BAD_ACTION, NON_FINITE = 0, 1, 2


def step_k(task: tk.Task, dt: float | None = None) -> StepK:
    m, sc, cfg = task.model, task.model.scene, task.config
    dt = cfg.dt_s if dt is None else dt
    return StepK(n_substeps=S.n_substeps(dt, m), finger_dynamics=sc.finger_dynamics, integrator=Integrator[sc.integrator],
                 coriolis=sc.coriolis, relaxation=m.relax, linear_thermal=m.linear_thermal,
                 action_repeat=cfg.action_repeat, markov_observation=cfg.markov_observation,
                 release_interlock=cfg.release_interlock)


def pack_shared(task: tk.Task, dt: float | None = None) -> np.ndarray:
    """The shared parameters of a task in the :data:`SHARED` layout."""
    m = task.model
    return SHARED.pack(m.finger, m.force, tk.task_k(task, dt), step_k(task, dt))


def pack_env(th: thermal.ThermalK, kin: thermal.KineticsK) -> np.ndarray:
    """(N_ENV_PARAMS, n_sets): the thermal/kinetics parameter sets of the kernel tuples in the
    :data:`ENV` layout (one row per field, contiguous over the sets)."""
    return ENV.pack(th, kin)


@njit
def _excursion(x, r):
    return fg.excursion_1(x[X_Q], x[X_Q + 1] - x[X_Q], x[X_Q + 2] - x[X_Q + 1], r)


@njit
def transition_1(x, bi, cur, thr, kinr, fm, fo, tkk, stp, o):
    """The core's transition of one env over one physics step of ``dt_s`` at the current
    ``cur`` (A), in place: the physics (:func:`sma_grip_env.system.step_env_1` with the env's
    parameter set ``thr``, ``kinr``), the state written back into the env's float row ``x``
    (:data:`STATE_SIZES` layout; without relaxation ``theta_v`` follows the joints), then the
    bookkeeping (:func:`sma_grip_env.envs.task.advance_1` on the book in ``x`` and the int row
    ``bi``) writing the step's outputs into ``o``. Returns ``(finite, ex, F)``: whether the new
    state is finite, the tendon excursion after the step (m) and the tendon force there (N). The env step (:func:`env_step`: ``action_repeat`` of these at the
    action's current) and the optimal planner's candidate rollouts
    (:func:`sma_grip_env.controllers.optimal._rollout_kernel`) both step through it."""
    relax = stp.relaxation
    ny = 9 if relax else 6
    T0 = x[X_T]
    ex_prev = _excursion(x, fm.r_m)
    # the finger state advances in place in the row
    T1, xi1, _, joule, _ = S.step_env_1(T0, x[X_XI], x[X_Q:X_Q + ny], cur, tkk.dt_s, stp.n_substeps, 0, thr,
                                        kinr, fm, fo, stp.finger_dynamics, stp.integrator, stp.coriolis, relax,
                                        stp.linear_thermal)
    return after_physics_1(x, bi, T0, ex_prev, T1, xi1, joule, fm, fo, tkk, relax, o)


@njit_inline
def after_physics_1(x, bi, T0, ex_prev, T1, xi1, joule, fm, fo, tkk, relax, o):
    """The end of :func:`transition_1` once the physics advanced the finger state in the row
    ``x`` to (T1, xi1) from T0 and the excursion ``ex_prev``: the row's T, xi (and theta_v
    without relaxation), the finiteness check and the bookkeeping; returns ``(finite, ex, F)``.
    The lane kernel (:mod:`sma_grip_env.envs.lanes`) ends each env's step with it too."""
    put_physics_1(x, T1, xi1, relax)
    ex = _excursion(x, fm.r_m)
    return after_physics_from_1(x, bi, T0, ex_prev, T1, ex, S.tendon_1(ex, xi1, fo)[0], joule, tkk, o)


@njit_inline
def put_physics_1(x, T1, xi1, relax):
    """T and xi into the row (the finger state is there already) and, without relaxation,
    theta_v following the joints."""
    x[X_T] = T1
    x[X_XI] = xi1
    if not relax:
        x[X_THV] = x[X_Q]
        x[X_THV + 1] = x[X_Q + 1] - x[X_Q]
        x[X_THV + 2] = x[X_Q + 2] - x[X_Q + 1]


@njit_inline
def after_physics_from_1(x, bi, T0, ex_prev, T1, ex, F, joule, tkk, o):
    """The rest of :func:`after_physics_1` from the excursion ``ex`` and the tendon force ``F``
    after the step (the lanes solve for F over the block)."""
    finite = True
    for j in range(N_STATE):
        if not math.isfinite(x[j]):
            finite = False
    tk.advance_1(tkk, x[X_BOOK:X_ACTION], bi, ex_prev, T0, ex, F, T1, joule, o)
    return finite, ex, F


@njit
def _env_step_one(e, Pe, X, XI, obs, fm, fo, tkk, stp):
    """Env ``e`` of :func:`env_step`; returns :data:`OK` or :data:`NON_FINITE`.

    One env step is ``action_repeat`` physics steps of ``dt_s`` at the same current (fewer if
    the episode ends inside it). Rewards and costs add up over them; the shaping is
    potential-based at the decision level, ``shaping_gamma * phi(end) - phi(start)`` (each
    physics step's bookkeeping pays ``shaping_gamma phi' - phi``; the ``(1 - shaping_gamma)
    phi`` of every inner step is paid back), so the agent's discount applies once per
    decision; a cycle that completes inside the step reports its metrics."""
    x = X[e]
    bi = XI[e]
    o = x[X_OUT:]
    cur = tk.current_1(x[X_ACTION], tkk)
    thr, kinr = _env_params(Pe, e if Pe.shape[1] > 1 else 0)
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
    for k in range(stp.action_repeat):
        cur_last = 0.0 if stp.release_interlock and not tk.grip_command_1(bi[tk.I_PHASE]) else cur
        finite, ex, F = transition_1(x, bi, cur_last, thr, kinr, fm, fo, tkk, stp, o)
        if not finite:
            status = NON_FINITE
        T1 = x[X_T]
        xi1 = x[X_XI]
        reward += o[tk.O_REWARD]
        cost += o[tk.O_COST]
        cycle_done = cycle_done or o[tk.O_CYCLE_DONE] > 0.5
        terminated, truncated = ends_1(bi, o, tkk)
        if terminated or truncated or status != OK:
            break
        if k < stp.action_repeat - 1 and tkk.reward_shaping_gamma != 1.0:
            # the inner step's phi is paid at gamma = 1: shaping telescopes over the decision
            payback += (1.0 - tkk.reward_shaping_gamma) * tk.potential_1(bi[tk.I_PHASE], bi[tk.I_CYCLE], ex, T1, tkk)
    if stp.action_repeat > 1:
        x[X_BOOK + tk.B_EP_RETURN] += payback
        o[tk.O_REWARD] = reward + payback
        o[tk.O_COST] = cost
        o[tk.O_CYCLE_DONE] = 1.0 if cycle_done else 0.0
    finish_1(x, bi, o, obs[e], truncated, cur_last, T1, xi1, F, fm, tkk, stp)
    return status


@njit_inline
def ends_1(bi, o, tkk):
    """(terminated, truncated) after a physics step whose outputs are in ``o``."""
    terminated = o[tk.O_TERMINATED] > 0.5
    return terminated, not terminated and bi[tk.I_EP_STEPS] * tkk.dt_s >= tkk.max_episode_s - 1e-9


@njit_inline
def finish_1(x, bi, o, obs, truncated, cur_last, T1, xi1, F, fm, tkk, stp):
    """The end of an env step: the outputs that only the whole step has, and the observation."""
    o[tk.O_TRUNCATED] = 1.0 if truncated else 0.0
    o[tk.O_CURRENT] = cur_last
    o[tk.O_TEMPERATURE_C] = T1 - KELVIN_OFFSET
    observe_1(T1, xi1, x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_QD], x[X_QD + 1], x[X_QD + 2], bi[tk.I_PHASE],
              x[X_BOOK + tk.B_T_PHASE], tkk, fm, F, obs)
    if stp.markov_observation:
        observe_markov_1(x[X_THV], x[X_THV + 1], x[X_THV + 2], bi[tk.I_CYCLE], bi[tk.I_EP_STEPS], tkk, obs)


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
    fm, fo, tkk, stp = _shared_params(borrowed(P))  # (borrowed: the force table, a view of P, counts no references)
    X, XI, obs = borrowed(X), borrowed(XI), borrowed(obs)  # (the caller holds the arrays)
    status = OK
    for e in range(X.shape[0]):
        if _env_step_one(e, Pe, X, XI, obs, fm, fo, tkk, stp) != OK:
            status = NON_FINITE
    return status


@njit
def env_step_single(P, Pe, X, XI, obs):
    """:func:`env_step` of a batch of one that also returns env 0's outputs as scalars:
    (status, reward, cost, terminated, truncated, cycle_done, current_A, temperature_C,
    episode_cost, phase) — the single env reads them from the call instead of from the row
    (one boxed tuple instead of a list and nine lookups in Python)."""
    status = env_step(P, Pe, X, XI, obs)
    o = X[0, X_OUT:]
    # (a bad action advanced nothing: its row may hold NaN outputs, so no phase is read from it)
    return (status, o[tk.O_REWARD], o[tk.O_COST], o[tk.O_TERMINATED] > 0.5, o[tk.O_TRUNCATED] > 0.5,
            o[tk.O_CYCLE_DONE] > 0.5, o[tk.O_CURRENT], o[tk.O_TEMPERATURE_C], o[tk.O_EPISODE_COST],
            int(o[tk.O_PHASE]) if status == OK else -1)


@njit
def _env_step_at(e, P, Pe, X, XI, obs):
    fm, fo, tkk, stp = _shared_params(borrowed(P))  # (borrowed: the force table, a view of P, counts no references)
    return _env_step_one(e, Pe, borrowed(X), borrowed(XI), borrowed(obs), fm, fo, tkk, stp)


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
    fm, fo, tkk, stp = _shared_params(borrowed(P))  # (borrowed: the force table, a view of P, counts no references)
    for e in idx:
        x = X[e]
        observe_1(x[X_T], x[X_XI], x[X_Q], x[X_Q + 1], x[X_Q + 2], x[X_QD], x[X_QD + 1], x[X_QD + 2],
                  XI[e, tk.I_PHASE], x[X_BOOK + tk.B_T_PHASE], tkk, fm,
                  force_1(x[X_XI], x[X_Q], x[X_Q + 1], x[X_Q + 2], fm, fo), obs[e])
        if stp.markov_observation:
            observe_markov_1(x[X_THV], x[X_THV + 1], x[X_THV + 2], XI[e, tk.I_CYCLE], XI[e, tk.I_EP_STEPS], tkk,
                             obs[e])


STEP_COLUMNS = (tk.O_REWARD, tk.O_COST, tk.O_EPISODE_COST, tk.O_CURRENT, tk.O_TEMPERATURE_C)
"""The outputs :func:`step_columns` gathers, in its rows' order."""


@njit
def step_columns(X, cols, flags):
    """A vector step's returns gathered from the output rows into contiguous rows: ``cols``
    (5, B) float the outputs :data:`STEP_COLUMNS`, ``flags`` (3, B) bool terminated, truncated
    and cycle done; returns (envs whose episode ended, envs whose cycle completed). One pass
    instead of a strided numpy copy or comparison per output (~1.5 us each at 1024 envs)."""
    n_done = n_cycle = 0
    for e in range(X.shape[0]):
        o = X[e, X_OUT:]
        for r in range(len(STEP_COLUMNS)):
            cols[r, e] = o[STEP_COLUMNS[r]]
        term, trunc, cyc = o[tk.O_TERMINATED] > 0.5, o[tk.O_TRUNCATED] > 0.5, o[tk.O_CYCLE_DONE] > 0.5
        flags[0, e], flags[1, e], flags[2, e] = term, trunc, cyc
        n_done += 1 if term or trunc else 0
        n_cycle += 1 if cyc else 0
    return n_done, n_cycle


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


_NEW_BOOK = tk.book_rows(tk.new_book(1, np.zeros(1)))  # a new book's rows (peak_T: the initial T_K)


def put_envs(buf: Buffers, idx, state: S.State) -> None:
    """Write a fresh state (batch len(idx), or 1 for all of them) and a new book
    (:func:`task.new_book`) into envs ``idx``."""
    n = len(idx)
    T = np.asarray(state.T_K, dtype=float)
    m = n if T.size == n else 1
    rows = np.empty((m, X_ACTION))  # the state and book columns (contiguous: X_BOOK = N_STATE), written at once
    for name, size in STATE_SIZES.items():
        at = _STATE_AT[name]
        rows[:, at:at + size] = np.asarray(getattr(state, name), dtype=float).reshape(m, size)
    rows[:, X_BOOK:] = _NEW_BOOK[0]
    rows[:, X_BOOK + tk.B_PEAK_T] = T.reshape(m)
    buf.X[idx, :X_ACTION] = rows
    buf.XI[idx] = _NEW_BOOK[1]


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
