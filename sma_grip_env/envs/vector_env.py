"""SMAGrip vectorized natively: one batched state, the same physics and task functions.

``SMAGripVectorEnv`` is a :class:`gymnasium.vector.VectorEnv` whose ``num_envs``
sub-environments share one batched :class:`~sma_grip_env.system.State` and call exactly
the functions the single env calls (no second copy of the equations).

Autoreset: ``AutoresetMode.SAME_STEP``. When a sub-env terminates or truncates, it is
reset within the same ``step``: the returned observation is the first observation of
the new episode, and ``info["final_obs"]`` / ``info["final_info"]`` (with masks
``info["_final_obs"]``, ``info["_final_info"]``) hold the last observation and info of
the finished episode. Seeding: ``reset(seed=s)`` seeds sub-env i with ``s + i``, which
makes sub-env i identical to ``SMAGripEnv`` reset with seed ``s + i``.

Lanes: from :data:`~sma_grip_env.envs.lanes.MIN_ENVS` (32) envs the step runs the envs in
lock-step blocks (:mod:`sma_grip_env.envs.lanes`, docs/model.md §5.3), where the block's
transcendentals come from glibc's vector math library: a sub-env then follows the single env
to ~3e-13 of each quantity's scale (a few ulp per transcendental), not bit for bit, and the same
sub-env gives the same numbers in any batch of 32 or more, threaded or not.
``SMA_GRIP_VECTOR_MATH=0`` (set before the import) keeps the scalar libm: bit for bit the
single env again. The quasi-static scene and integrators other than ROS2 run env by env.

Threads: ``parallel=True`` (opt-in) spreads the envs over numba's threads
(``NUMBA_NUM_THREADS``) with the same per-env function; the results are identical to the
serial step (a failed solve in a sub-env is a non-finite state either way). Worth
it from a few hundred envs on a machine with idle cores. Caveats of numba's threading layer:
with GNU OpenMP (numba's default layer where TBB is not installed) a process that forks
after a threaded step dies in the child when the child steps threaded too (use the spawn or
forkserver start methods, as SB3's SubprocVecEnv does, or ``NUMBA_THREADING_LAYER=workqueue``),
and beside torch two OpenMP thread pools share the cores.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import system as S
from ..params import KELVIN_OFFSET
from . import core
from . import kernel as K
from . import task as tk
from .observation import obs_bounds

def add_infos(infos: dict[str, Any], env_infos: list[dict[str, Any]], idx, num_envs: int) -> dict[str, Any]:
    """Gymnasium's ``VectorEnv._add_info`` of ``env_infos[k]`` for env ``idx[k]``, for every k in
    turn, done key by key over all of them (the same arrays, dtypes, masks and key order;
    tests/test_vector_env.py compares the two). One ``_add_info`` per env was a third of a step
    in which a thousand envs ended their episodes."""
    if not env_infos:
        return infos
    keys0 = env_infos[0].keys()
    if all(d.keys() == keys0 for d in env_infos):  # (the usual case: every env has every key, in env 0's order)
        columns = [(key, idx, [d[key] for d in env_infos]) for key in keys0]
    else:  # the keys in the order they first appear
        keys: dict[str, None] = {}
        for d in env_infos:
            keys.update(dict.fromkeys(d))
        columns = []
        for key in keys:
            rows = [(i, d[key]) for i, d in zip(idx, env_infos) if key in d]
            columns.append((key, [i for i, _ in rows], [v for _, v in rows]))
    for key, at, values in columns:
        first = values[0]
        few = len(at) < 32  # (item by item: cheaper than numpy's fancy indexing for a few envs)
        if key == "final_obs":
            array = infos["final_obs"] if "final_obs" in infos else np.full(num_envs, fill_value=None, dtype=object)
            for i, v in zip(at, values):
                array[i] = v
        elif isinstance(first, dict):
            array = add_infos(infos.get(key, {}), values, at, num_envs)
        else:
            if key in infos:
                array = infos[key]
            elif type(first) in (int, float, bool) or issubclass(type(first), np.number):
                array = np.zeros(num_envs, dtype=type(first))
            elif isinstance(first, np.ndarray):
                array = np.zeros((num_envs, *first.shape), dtype=first.dtype)
            else:
                array = np.full(num_envs, fill_value=None, dtype=object)
            if few or array.dtype == object:
                for i, v in zip(at, values):
                    array[i] = v
            else:
                array[at] = values
        mask = infos.get(f"_{key}", np.zeros(num_envs, dtype=np.bool_))
        if few:
            for i in at:
                mask[i] = True
        else:
            mask[at] = True
        infos[key], infos[f"_{key}"] = array, mask
    return infos


class SMAGripVectorEnv(core.BufferViews, VectorEnv):
    """Batched SMAGrip (see :class:`~sma_grip_env.envs.grip_env.SMAGripEnv` for the task)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.SAME_STEP}
    autoreset_mode = AutoresetMode.SAME_STEP  # also an attribute, as on Gymnasium's own vector envs (TorchRL reads it)

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, parallel: bool = False,
                 **kwargs: Any) -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not isinstance(parallel, bool):
            raise ValueError(f"parallel must be True or False, got {parallel!r}")
        kwargs.pop("max_episode_steps", None)
        self.parallel = parallel  # step the envs over numba's threads (see the module docstring)
        self.config = tk.TaskConfig.from_kwargs(**kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.config.decision_s)))}
        self.base_task = tk.compile_task(self.config)
        self._task: tk.Task | None = self.base_task
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.single_observation_space = spaces.Box(*obs_bounds(self.config.markov_observation), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self._core = core.make_params(self.base_task)
        self._sampled: list[dict[str, float]] = [{} for _ in range(num_envs)]
        self._presets: list = [self.base_task.preset] * num_envs   # None: randomized, built when asked
        self.state: S.State | None = None   # views into the compiled step's buffers (updated in place)
        self.book: tk.Book | None = None
        self.last_current_A = np.zeros(num_envs)
        self._renderer = None
        self._buf = K.new_buffers(num_envs, self.config.markov_observation)
        self._views = K.views(self._buf)   # State / Book views of the buffers (follow every step)
        self._Pe = self._core.nominal_set   # (kernel.ENV rows, 1 or num_envs): the envs' parameter sets
        self._cols = np.empty((len(K.STEP_COLUMNS), num_envs))  # a step's returns (kernel.step_columns)
        self._flags = np.empty((3, num_envs), dtype=bool)

    @property
    def presets(self) -> tuple:
        """The parameter set (Preset) of every sub-env for its current episode (randomized
        ones differ from ``base_task.preset``; built when asked)."""
        for i, pre in enumerate(self._presets):
            if pre is None:
                self._presets[i] = tk.randomized_preset(self.base_task.preset, self._sampled[i])
        return tuple(self._presets)

    # ------------------------------------------------------------------ helpers
    @property
    def task(self) -> tk.Task:
        """The task with every sub-env's parameter set (built when asked: a reset of one env
        does not rebuild the others')."""
        if self._task is None:
            presets = self.presets
            model = self.base_task.model if all(p is self.base_task.preset for p in presets) else \
                S.with_parameter_sets(self.base_task.model, [p.params for p in presets])
            self._task = self.base_task._replace(model=model)
        return self._task

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any]) -> None:
        options = dict(options)
        randomize = options.pop("randomize", None)
        T0_C = options.pop("initial_temperature_C", None)
        if options:
            raise ValueError(f"unknown reset option(s): {', '.join(sorted(options))}")
        randomize = self.config.randomization.enabled if randomize is None else bool(randomize)
        T0 = None if T0_C is None else float(T0_C) + KELVIN_OFFSET
        if randomize and self._Pe is self._core.nominal_set:
            self._Pe = np.repeat(self._core.nominal_set, self.num_envs, axis=1)
        sampled = core.reset_envs(self._core, self._buf, self._Pe, idx, [self._rngs[i] for i in idx], randomize, T0)
        for i, s in zip(idx, sampled):
            self._sampled[i] = s
            self._presets[i] = None if s else self.base_task.preset
        if self._Pe is not self._core.nominal_set and not any(self._sampled):
            self._Pe = self._core.nominal_set
        self._task = None
        self.state, self.book = self._views
        self.last_current_A[idx] = 0.0

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed if isinstance(seed, int) else None)
        if isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        elif seed is None:
            seeds = [None] * self.num_envs
        else:
            if len(seed) != self.num_envs:
                raise ValueError(f"need {self.num_envs} seeds, got {len(seed)}")
            seeds = list(seed)
        for i, s in enumerate(seeds):
            if s is not None or self.state is None:
                self._rngs[i] = seeding.np_random(s)[0]
        self._reset_envs(np.arange(self.num_envs), options or {})
        idx = [i for i in range(self.num_envs) if self._sampled[i]]
        infos = add_infos({}, [{"sampled_parameters": dict(self._sampled[i])} for i in idx], idx, self.num_envs)
        return self._buf.obs.copy(), infos

    def step(self, actions):
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        buf = self._buf
        buf.action[:] = K.real_actions(actions, self.num_envs)
        status = core.transition(self._core, self._Pe, buf, self.parallel)
        if status:
            if status == K.BAD_ACTION:
                raise ValueError(f"action must be finite, got {np.asarray(actions).tolist()}")
            raise K.non_finite_error()
        out = buf.out
        n_done, n_cycle = K.step_columns(buf.X, self._cols, self._flags)
        reward, cost, episode_cost, current, temperature_C = self._cols.copy()  # (rows of one new array)
        terminated, truncated, cycle_done = self._flags.copy()
        self.last_current_A = current
        obs = buf.obs.copy()
        infos: dict[str, Any] = {"cost": cost, "episode_cost": episode_cost, "current_A": current.copy(),
                                 "temperature_C": temperature_C}
        if n_cycle:
            idx = np.flatnonzero(cycle_done).tolist()
            infos = add_infos(infos, [{"cycle": dict(zip(tk.METRICS, out[i, tk.O_METRICS:].tolist()))} for i in idx],
                              idx, self.num_envs)
        if not n_done:
            return obs, reward, terminated, truncated, infos
        done = np.flatnonzero(terminated | truncated)
        finals = [tk.step_info(self.book, out[i].tolist(), i, True) for i in done]
        final_obs = obs[done].copy()
        self._reset_envs(done, {})
        obs[done] = buf.obs[done]
        idx = done.tolist()
        infos = add_infos(infos, [{"final_obs": final_obs[j], "final_info": finals[j],
                                   **({"sampled_parameters": dict(self._sampled[i])} if self._sampled[i] else {})}
                                  for j, i in enumerate(idx)], idx, self.num_envs)
        return obs, reward, terminated, truncated, infos

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import FingerRenderer

        if self._renderer is None:
            self._renderer = FingerRenderer(self.task)
        return self._renderer.draw(self.state, self.book, self.task, float(self.last_current_A[0]), index=0)

    def close_extras(self, **kwargs: Any) -> None:
        self._renderer = None
