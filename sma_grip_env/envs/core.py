"""The functional core of the SMAGrip envs: ``initial``, ``transition``, ``observe``, ``reward``
and ``terminal`` over explicit parameters (the shape of Gymnasium's ``FuncEnv`` and gymnax).

:class:`SMAGripEnv <sma_grip_env.envs.grip_env.SMAGripEnv>` (a batch of one) and
:class:`SMAGripVectorEnv <sma_grip_env.envs.vector_env.SMAGripVectorEnv>` are thin adapters
over these functions; both reset through :func:`reset_envs` and step through
:func:`transition`.

* :class:`Params`: what the compiled step reads — the nominal task, its shared parameter
  vector (:data:`kernel.SHARED <sma_grip_env.envs.kernel.SHARED>`) and its nominal parameter
  set (one column of :data:`kernel.ENV <sma_grip_env.envs.kernel.ENV>`). Domain
  randomization is *another column* of the per-env parameter matrix (:func:`parameter_set`):
  no task is compiled at a reset (the randomized :class:`~sma_grip_env.envs.task.Task`, for
  rendering and the optimal oracle, is built only when asked: :func:`randomized_task`).
* The env state is the kernel's :class:`~sma_grip_env.envs.kernel.Buffers` (state, task
  book, action and the step's outputs of every env in one float and one int row):
  :func:`transition` advances it *in place* (a copy per step would cost more than the
  step's Python), :func:`reward` / :func:`terminal` read the last step's outputs from it.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np

from .. import system as S
from ..physics import kinetics as kn
from ..physics import thermal
from ..physics._jit import entry_point
from . import kernel as K
from . import lanes
from . import task as tk


class Params(NamedTuple):
    """The explicit parameters of the core: the nominal task and its packed forms."""

    task: tk.Task              # the nominal task: config, preset, thresholds, model
    shared: np.ndarray         # kernel.SHARED layout (finger, force law, task numbers, step switches)
    nominal_set: np.ndarray    # (kernel.N_ENV_PARAMS, 1): the nominal thermal/kinetics parameter set
    nominal_initial: S.State   # batch 1: :func:`initial` of the nominal set at its ambient (every nominal reset)


def make_params(task: tk.Task) -> Params:
    m = task.model
    nominal = K.pack_env(m.thermal, m.kinetics)
    p = Params(task=task, shared=K.pack_shared(task), nominal_set=nominal, nominal_initial=None)
    state = initial(p, nominal)
    for a in state:
        a.setflags(write=False)   # shared by every nominal reset (put_envs copies it into the rows)
    return p._replace(nominal_initial=state)


class _Drawn:
    """A parameter block with some values replaced (read-only): a randomized draw's thermal or
    kinetics parameters without building (and re-validating) the dataclass — every draw is
    valid once the corners of the ranges are (:meth:`task.Randomization.corners`, checked when
    the task is compiled)."""

    def __init__(self, base: Any, values: dict[str, float]) -> None:
        self._base, self._values = base, values

    def __getattr__(self, name: str):
        values = self.__dict__["_values"]
        return values[name] if name in values else getattr(self.__dict__["_base"], name)


def parameter_set(p: Params, sampled: dict[str, float] | None) -> np.ndarray:
    """The (kernel.N_ENV_PARAMS, 1) parameter set of a randomized draw (None: the nominal
    one): :func:`task.randomized_values` through :func:`system.thermal_blocks`, the same
    functions (so the same numbers) as compiling the randomized preset."""
    if not sampled:
        return p.nominal_set
    pp = p.task.preset.params
    thv, kinv = tk.randomized_values(pp.thermal, pp.kinetics, sampled)
    th, kin, _ = S.thermal_blocks(pp.coil, _Drawn(pp.thermal, thv), _Drawn(pp.kinetics, kinv), p.task.model.scene)
    return K.pack_env(th, kin)


def randomized_task(p: Params, sampled: dict[str, float] | None) -> tk.Task:
    """The compiled task of a draw (None: the nominal task), held to the nominal limits."""
    if not sampled:
        return p.task
    pre = tk.randomized_preset(p.task.preset, sampled)
    return tk.compile_task(p.task.config, pre, limits_from=p.task)


_INITIAL_ROWS = ((thermal.ThermalK, "T_amb_K"), (thermal.KineticsK, "As_K"), (thermal.KineticsK, "Af_K"))


def initial(p: Params, sets: np.ndarray, T0_K: float | None = None) -> S.State:
    """The initial state of one env per column of ``sets`` (kernel.ENV layout): at rest in
    static equilibrium at ``T0_K`` (default: each set's ambient), xi on the heating curve
    (:func:`system.initial_state` with those parameter sets; the finger and force law are shared)."""
    n = sets.shape[1]
    T_amb, As, Af = (sets[K.ENV.row(block, name)] for block, name in _INITIAL_ROWS)
    T = np.array(np.broadcast_to(T_amb if T0_K is None else T0_K, (n,)), dtype=float)
    xi = np.array(kn.cosine_curve(T, As, Af), dtype=float).reshape(n)
    if p.nominal_initial is None:
        theta = S.equilibrium_theta(xi, p.task.model)
    else:  # the equilibrium depends on xi alone (the finger and the force law are shared): solved
        # once per distinct xi, the nominal one (a draw whose ambient is below As has it) solved already
        theta = np.empty((n, 3))
        known = xi == p.nominal_initial.xi[0]
        theta[known] = p.nominal_initial.theta_v[0]
        if not known.all():
            theta[~known] = S.equilibrium_theta(xi[~known], p.task.model)
    q = S.fg.q_from_theta(theta)
    return S.State(T_K=T, xi=xi, q=q, qd=np.zeros_like(q), theta_v=theta.copy())


def reset_envs(p: Params, buf: K.Buffers, Pe: np.ndarray, idx: Sequence[int], rngs: Sequence[np.random.Generator],
               randomize: bool, T0_K: float | None = None) -> list[dict[str, float]]:
    """Reset envs ``idx`` of the buffers in place: draw each one's parameters (``randomize``;
    ``rngs[j]`` is env ``idx[j]``'s generator), write its parameter set into its column of
    ``Pe`` (unless ``Pe`` is ``p.nominal_set``, the one column all envs share while none is
    randomized), its initial state and a new book, and its observation. Returns the draws
    (empty dicts where nominal)."""
    idx = np.asarray(idx, dtype=np.int64)
    rnd = p.task.config.randomization
    sampled = [tk.draw(rnd, rng) if randomize else {} for rng in rngs]
    if randomize:
        sets = np.concatenate([parameter_set(p, s) for s in sampled], axis=1)
    else:
        sets = np.repeat(p.nominal_set, len(idx), axis=1)
    if Pe is not p.nominal_set:
        Pe[:, idx] = sets
    elif randomize:
        raise ValueError("reset_envs: a randomized reset writes a per-env parameter matrix, not the nominal set")
    nominal = not randomize and T0_K is None
    K.put_envs(buf, idx, p.nominal_initial if nominal else initial(p, sets, T0_K))
    observe(p, Pe, buf, idx)
    return sampled


def transition(p: Params, Pe: np.ndarray, buf: K.Buffers, parallel: bool = False) -> int:
    """Advance every env of the buffers by one env step at the actions in ``buf.action`` (in
    place); returns the kernel's status (:data:`kernel.OK`, ``BAD_ACTION``, ``NON_FINITE``).
    Batches of at least :data:`lanes.MIN_ENVS` envs step as lanes (:mod:`sma_grip_env.envs.lanes`,
    with libmvec's transcendentals where :data:`lanes.VECTOR_MATH`), smaller ones env by env."""
    if buf.X.shape[0] >= lanes.MIN_ENVS:
        if parallel:
            return lanes.env_step_lanes_parallel(p.shared, Pe, buf.X, buf.XI, buf.obs, lanes.VECTOR_MATH)
        return lanes.env_step_lanes(p.shared, Pe, buf.X, buf.XI, buf.obs, lanes.VECTOR_MATH)
    return (K.env_step_parallel if parallel else K.env_step)(p.shared, Pe, buf.X, buf.XI, buf.obs)


def transition_single_entry(p: Params, Pe: np.ndarray, buf: K.Buffers):
    """:func:`transition` of a batch of one as the compiled function ``f(p.shared, Pe, buf.X,
    buf.XI, buf.obs)`` for these arrays' types (:func:`sma_grip_env.physics._jit.entry_point`:
    no per-call type resolution by numba's dispatcher, 0.58 against 0.77 µs a call; the single
    env binds it to its buffers at reset). It returns env 0's outputs as Python scalars:
    (status, reward, cost, terminated, truncated, cycle_done, current_A, temperature_C,
    episode_cost, phase) (:func:`kernel.env_step_single`). Later calls must pass arrays of the
    same types (every env's buffers and parameter sets are)."""
    return entry_point(K.env_step_single, (p.shared, Pe, buf.X, buf.XI, buf.obs))


def observe(p: Params, Pe: np.ndarray, buf: K.Buffers, idx) -> np.ndarray:
    """The observation of envs ``idx`` written into ``buf.obs[idx]`` (after a reset; a
    transition writes every env's); returns ``buf.obs``."""
    K.env_observe(p.shared, Pe, buf.X, buf.XI, np.asarray(idx, dtype=np.int64), buf.obs)
    return buf.obs


def reward(buf: K.Buffers) -> np.ndarray:
    """The last transition's reward per env (a view)."""
    return buf.out[:, tk.O_REWARD]


def terminal(buf: K.Buffers) -> tuple[np.ndarray, np.ndarray]:
    """(terminated, truncated) of the last transition per env, bool arrays."""
    return buf.out[:, tk.O_TERMINATED] > 0.5, buf.out[:, tk.O_TRUNCATED] > 0.5


class BufferViews:
    """Pickling of an env adapter whose ``state`` / ``book`` are views into its kernel buffers
    ``_buf`` (:func:`kernel.views`): the buffers are pickled once and the views rebuilt."""

    def __getstate__(self):
        d = dict(self.__dict__)
        d["state"] = d["book"] = d["_views"] = None  # views into _buf: rebuilt on unpickling
        d["_had_state"] = self.state is not None
        return d

    def __setstate__(self, d):
        had = d.pop("_had_state", False)
        self.__dict__.update(d)
        self._views = K.views(self._buf)
        if had:
            self.state, self.book = self._views
