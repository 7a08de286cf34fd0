"""SMAGrip: the single Gymnasium environment (a thin layer over the pure model)."""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import system as S
from ..params import KELVIN_OFFSET
from . import core
from . import kernel as K
from . import task as tk
from .observation import N_OBS, OBS_TABLE_MARKOV, obs_bounds, observation_table_markdown


class SMAGripEnv(core.BufferViews, gym.Env):
    """
    ## Description

    A NiTi (Flexinol 0.015 in) coil pulls a tendon that curls a 3D-printed TPU finger of
    three links joined by beam flexures (Tangestanian 2022). The action is the wire
    current: Joule heat warms the wire, it transforms to austenite, contracts and closes
    the finger; with the current off it cools, returns to martensite and the flexures pull
    the finger open. The task is the grip-release cycle: close on a grip command, hold
    closed for ``t_hold_s``, open after the release command — as fast as possible without
    overheating the wire above ``T_max``. Each episode holds ``n_cycles`` cycles.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the current command, mapped affinely to
    ``[0, I_max_A]`` amperes (values outside [-1, 1] are clipped; NaN/inf raise
    ``ValueError``).

    ## Observation Space

    ``Box(low, high, (13,), float32)``; values are clipped into the bounds.

    {observation_table}

    With ``markov_observation=True`` (``Box(low, high, (18,), float32)``) five entries follow,
    and the observation then holds the whole state of the task (the relaxation angles decide
    where a finger that is held creeps, the cycles and the time left what the rest of the
    episode is worth):

    {markov_rows}

    ## Rewards

    Per physics step (all rates times ``dt``): ``-time`` while the episode runs;
    ``-overheat * (T - T_max)/10 K``; ``-not_held`` while holding with the finger below the
    hold threshold; ``-energy * i^2 R dt``;
    ``-(damage + time * max_episode_s)`` once if the damage temperature is exceeded (it ends
    the episode; charging the whole time budget means that ending early never pays). With these
    defaults every step of an unfinished episode costs at least ``time * dt`` and nothing
    pays, so for an agent with any discount factor finishing sooner is better and never
    finishing is worst. Opt-in: potential-based shaping ``shaping_gamma * phi' - phi``
    (:func:`~sma_grip_env.envs.task.potential`: heating and closing while gripping, cooling
    and opening while releasing, and completing cycles raise phi), on with
    ``reward=dict(shaping=1.0, shaping_thermal=1.0, shaping_gamma=GAMMA)`` where GAMMA is the
    agent's discount factor (required; that keeps the optimal policy unchanged, Ng et al. 1999).
    The shipped PPO policies were trained with shaping and GAMMA = 0.998 (their
    ``runs/*/config.yaml`` ``env_kwargs``). Weights: ``reward=dict(...)``
    (:class:`~sma_grip_env.envs.task.RewardWeights`). The constraint signal is separate:
    ``info["cost"] = 1.0`` on every step with T > T_max, else 0.0 (Safety-Gymnasium
    convention); ``info["episode_cost"]`` is its running sum. Step infos also hold
    ``current_A``, ``temperature_C`` (numpy float64, a Python float subclass, like ``cost``)
    and ``phase`` (an index into :data:`sma_grip_env.envs.task.PHASE_NAMES`: closing,
    holding, opening, done).

    ## Starting State

    At rest in static equilibrium (gravity, martensite coil) at ambient temperature, wire
    fully martensitic, the grip command on. ``options={"initial_temperature_C": T}``
    starts at another temperature (xi on the heating curve), ``options={"randomize":
    bool}`` switches domain randomization for that reset.

    ## Episode End

    Terminated when ``n_cycles`` cycles are complete or the wire exceeds the damage
    temperature ``T_damage_C``; truncated after ``max_episode_s`` of simulated time for any
    ``dt_s`` (the one time limit: no ``max_episode_steps`` is registered). Each completed cycle puts its metrics in
    ``info["cycle"]`` (close_latency_s, open_latency_s, cycle_time_s, peak_temperature_C,
    time_above_T_max_s, energy_J, grip_force_N, held_fraction); the final step's info has
    ``info["episode_metrics"]`` totals (not ``"episode"``, which Monitor wrappers own;
    ``episode_steps`` counts physics steps).

    ## Decision interval

    ``action_repeat=k`` (default 1): each env step holds the action for ``k`` physics steps of
    ``dt_s`` (the physics and the task bookkeeping still run at ``dt_s``; the step ends early
    if the episode does). The reward is the sum over them, with the shaping potential-based at
    the decision level (``shaping_gamma * phi(end) - phi(start)``, so ``shaping_gamma`` is the
    agent's discount per decision); ``info["cost"]`` counts the physics steps above T_max
    (``info["episode_cost"] * dt_s`` is the time above it); a cycle completed inside the step
    reports its metrics; the time limit is still ``max_episode_s``. The decision interval
    ``k * dt_s`` must not exceed ``t_hold_s``.

    ## Arguments

    ``gymnasium.make("sma_grip_env:SMAGrip-v0", preset="default", scene="full", dt_s=0.02,
    I_max_A=2.5, T_max_C=None, T_damage_C=None, t_hold_s=1.0, n_cycles=3,
    closed_fraction=0.9, hold_fraction=0.8, open_fraction=0.5, stroke_reference_s=5.0,
    max_episode_s=120.0, action_repeat=1, markov_observation=False,
    reward={...}, randomization={...} or True, render_mode=None)`` — see
    :class:`~sma_grip_env.envs.task.TaskConfig`. ``preset`` is a preset name or a YAML
    path. Thresholds are fractions of the stroke from the cold static equilibrium to the
    excursion reached with the wire held austenitic for ``stroke_reference_s`` (5 s; the
    austenitic equilibrium for elastic flexures — the calibrated hysteretic flexures only
    creep toward theirs), so they are reachable for every preset and randomization.

    The native vector env (``gymnasium.make_vec("sma_grip_env:SMAGrip-v0", num_envs=N,
    vectorization_mode="vector_entry_point", ...)``, :class:`~sma_grip_env.envs.vector_env.SMAGripVectorEnv`)
    takes the same arguments, plus ``parallel=False|True``: spread the envs over numba's
    threads (opt-in; identical results; see its module docstring for the fork caveat).

    ## References

    A. Tangestanian, "Design of a shape memory alloy coil actuated robotic finger with
    compliant joint antagonists", MASc thesis, York University, 2022.

    A. Y. Ng, D. Harada, S. Russell, "Policy invariance under reward transformations: theory
    and application to reward shaping", ICML 1999.

    ## Version History

    * v0: initial release; reward shaping off by default (an opt-in with the agent's
      discount) since issue 18.

    ## Example

    >>> import gymnasium as gym, sma_grip_env
    >>> env = gym.make("sma_grip_env:SMAGrip-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((13,), dtype('float32'))
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.high)
    >>> type(reward), type(terminated), float(info["cost"])
    (<class 'float'>, <class 'bool'>, 0.0)
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self.config = tk.TaskConfig.from_kwargs(**kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.config.decision_s)))}
        self._base_task = tk.compile_task(self.config)
        self._core = core.make_params(self._base_task)
        self._task: tk.Task | None = self._base_task
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(*obs_bounds(self.config.markov_observation), dtype=np.float32)
        self.state: S.State | None = None   # views into the compiled step's buffers (updated in place)
        self.book: tk.Book | None = None
        self.sampled: dict[str, float] = {}
        self.last_current_A = 0.0
        self._renderer = None
        self._buf = K.new_buffers(1, self.config.markov_observation)
        self._views = K.views(self._buf)   # State / Book views of the buffers (follow every step)
        self._obs0 = self._buf.obs[0]      # the observation row (a view; copied into each step's return)
        self._Pe = self._core.nominal_set   # this episode's parameter set (kernel.ENV layout)
        self._entries: dict[bool, Any] = {}  # the compiled step by the parameter set's writeability
        self._step = None                    # it, bound to this episode's arrays (_bind)

    @property
    def task(self) -> tk.Task:
        """This episode's task (randomized: compiled when first asked, :func:`core.randomized_task`)."""
        if self._task is None:
            self._task = core.randomized_task(self._core, self.sampled)
        return self._task

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        randomize = bool(options.pop("randomize", self.config.randomization.enabled))
        T0_C = options.pop("initial_temperature_C", None)
        if options:
            raise ValueError(f"unknown reset option(s): {', '.join(sorted(options))}")
        T0 = None if T0_C is None else float(T0_C) + KELVIN_OFFSET
        buf = self._buf
        Pe = np.empty_like(self._core.nominal_set) if randomize else self._core.nominal_set
        self.sampled = core.reset_envs(self._core, buf, Pe, [0], [self.np_random], randomize, T0)[0]
        self._Pe = Pe
        self._step = self._bind(Pe)
        self._task = None if self.sampled else self._base_task
        self.state, self.book = self._views
        self.last_current_A = 0.0
        info = {"sampled_parameters": dict(self.sampled)} if self.sampled else {}
        if self.render_mode == "human":
            self.render()
        return buf.obs[0].copy(), info

    def step(self, action):
        buf = self._buf
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        if type(action) is np.ndarray and action.dtype.kind == "f" and action.size == 1:
            buf.action[0] = action.item()
        else:
            buf.action[0] = K.real_actions(action, 1)[0]
        status, reward, cost, terminated, truncated, cycle_done, current, temperature_C, episode_cost, phase = \
            self._step()
        if status:
            if status == K.BAD_ACTION:
                raise ValueError(f"action must be finite, got {np.asarray(action).tolist()}")
            raise K.non_finite_error()
        self.last_current_A = current
        info = tk.info_1(cost, episode_cost, current, phase, temperature_C)
        if cycle_done:
            info["cycle"] = dict(zip(tk.METRICS, buf.out[0, tk.O_METRICS:].tolist()))
        if terminated or truncated:
            info["episode_metrics"] = tk.episode_metrics(self.book, 0)
        if self.render_mode == "human":
            self.render()
        return self._obs0.copy(), reward, terminated, truncated, info

    def _bind(self, Pe: np.ndarray):
        """The compiled step (:func:`core.transition_single_entry`) bound to this env's buffers
        and parameter set ``Pe``: a call without arguments."""
        entry = self._entries.get(Pe.flags.writeable)
        if entry is None:
            entry = self._entries[Pe.flags.writeable] = core.transition_single_entry(self._core, Pe, self._buf)
        buf = self._buf
        return functools.partial(entry, self._core.shared, Pe, buf.X, buf.XI, buf.obs)

    def __getstate__(self):
        d = super().__getstate__()
        d["_obs0"] = None   # a view into _buf: rebuilt on unpickling
        d["_entries"], d["_step"] = {}, None  # compiled functions: bound again on unpickling
        return d

    def __setstate__(self, d):
        super().__setstate__(d)
        self._obs0 = self._buf.obs[0]
        if self.state is not None:
            self._step = self._bind(self._Pe)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'.")
            return None
        from .render import FingerRenderer

        if self._renderer is None:
            self._renderer = FingerRenderer(self.task, human=self.render_mode == "human")
        frame = self._renderer.draw(self.state, self.book, self.task, self.last_current_A, index=0)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _markov_rows() -> str:
    rows = observation_table_markdown(markov=True).splitlines()
    return "\n    ".join(rows[:2] + rows[2 + N_OBS:])


# the tables of the docstring come from the observation layout (observation.OBS_TABLE_MARKOV)
assert len(OBS_TABLE_MARKOV) == N_OBS + 5
SMAGripEnv.__doc__ = SMAGripEnv.__doc__.replace(
    "{observation_table}", observation_table_markdown().replace("\n", "\n    ")).replace("{markov_rows}", _markov_rows())
