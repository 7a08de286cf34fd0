"""The controller interface shared by every baseline (and the PPO policy wrapper).

A controller is used the same way on the single env and on the vector env::

    ctrl.reset(env)                      # SMAGripEnv (wrapped or not) / SMAGripVectorEnv / a Task
    obs, info = env.reset(seed=0)
    while ...:
        obs, *_ = env.step(ctrl.act(obs))

``act(obs)`` takes one observation ``(n_obs,)`` or a batch ``(n_envs, n_obs)`` and returns
actions of shape ``(1,)`` or ``(n_envs, 1)`` (float32, in [-1, 1]; the env maps them
affinely to a current in [0, I_max]).

What a controller may read: the documented observation vector
(:data:`sma_grip_env.envs.observation.OBS_TABLE`; indices below) and the env's task
(:class:`~sma_grip_env.envs.task.Task`: ``config.dt_s``, ``config.I_max_A``, the
thresholds, ``T_max_K`` and the nominal preset). Only the model-based ``optimal``
controller goes further: it is an oracle that reads the simulator state and the
per-episode (possibly randomized) parameters through :class:`EnvHandle`.

Cycle clock: every controller keeps, per env, the time since the current cycle's grip
command. A cycle starts where the observation shows the closing phase with
``time_in_phase_s == 0`` — at a reset (also a vector env's autoreset) and at the grip
command that follows an opened finger; the task resets ``time_in_phase`` to exactly 0 only
at phase changes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..envs import task as tk
from ..envs.observation import N_OBS_MARKOV, OBS_NAMES

# observation indices (OBS_TABLE)
OBS_T_C = OBS_NAMES.index("temperature_C")
OBS_XI = OBS_NAMES.index("austenite_fraction")
OBS_FORCE = OBS_NAMES.index("tendon_force_N")
OBS_GRIP = OBS_NAMES.index("grip_command")
OBS_T_PHASE = OBS_NAMES.index("time_in_phase_s")
OBS_HOLDING = OBS_NAMES.index("holding")
OBS_PROGRESS = OBS_NAMES.index("closure_progress")
N_OBS = len(OBS_NAMES)

# controller-side phase codes (from the observation)
CLOSING, HOLDING, OPENING = tk.CLOSING, tk.HOLDING, tk.OPENING


class EnvHandle:
    """Uniform access to a single env, a vector env, or a bare compiled task.

    * ``base_task``: the nominal task (what a non-oracle controller may know);
    * ``task_for(i)``: sub-env i's task with its actual (possibly randomized) parameters;
    * ``state_for(i)``: sub-env i's simulator state (batch of one) or None for a bare task.
    """

    def __init__(self, env_or_task: Any, n_envs: int = 1) -> None:
        self._env = None
        self._venv = None
        if isinstance(env_or_task, tk.Task):
            self.base_task = env_or_task
            self.n_envs = int(n_envs)
        else:
            from ..envs.vector_env import SMAGripVectorEnv

            env = env_or_task
            if isinstance(env, SMAGripVectorEnv):
                self._venv = env
                self.base_task = env.base_task
                self.n_envs = env.num_envs
            else:
                inner = getattr(env, "unwrapped", env)
                if not hasattr(inner, "task") or not isinstance(inner.task, tk.Task):
                    raise TypeError(f"expected an SMAGrip env, SMAGripVectorEnv or Task, got {type(env).__name__}")
                self._env = inner
                self.base_task = getattr(inner, "_base_task", inner.task)
                self.n_envs = 1
        if self.n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs!r}")
        self._task_cache: dict[Any, tk.Task] = {}

    @property
    def has_state(self) -> bool:
        return self._env is not None or self._venv is not None

    def task_for(self, i: int) -> tk.Task:
        if self._env is not None:
            return self._env.task
        if self._venv is not None:
            pre = self._venv.presets[i]  # per-env (randomized) presets of SMAGripVectorEnv
            if pre is self.base_task.preset:
                return self.base_task
            key = pre.params
            if key not in self._task_cache:
                if len(self._task_cache) > 256:
                    self._task_cache.clear()
                # as SMAGripEnv does for a randomized wire: nominal T_max / T_damage
                self._task_cache[key] = tk.compile_task(self.base_task.config, pre, limits_from=self.base_task)
            return self._task_cache[key]
        return self.base_task

    def cycle_for(self, i: int) -> int | None:
        """Sub-env i's index of the current cycle (completed cycles), or None for a bare task."""
        src = self._env if self._env is not None else self._venv
        book = getattr(src, "book", None)
        if book is None:
            return None
        return int(np.asarray(book.cycle).reshape(-1)[0 if self._env is not None else i])

    def state_for(self, i: int):
        from .. import system as S

        src = self._env if self._env is not None else self._venv
        if src is None or src.state is None:
            return None
        st = src.state
        j = 0 if self._env is not None else i
        return S.State(*(np.array(a[j:j + 1], dtype=float) for a in st))


class Controller:
    """Base class: observation handling, the per-env cycle clock, current -> action.

    Subclasses implement :meth:`_current` (amperes per env) and may override
    :meth:`_on_reset`. ``name`` is the registry name; ``settings()`` the parameters.
    """

    name = "controller"

    def __init__(self) -> None:
        self.handle: EnvHandle | None = None

    # ------------------------------------------------------------------ interface
    def reset(self, env_or_task: Any, n_envs: int = 1) -> "Controller":
        self.handle = EnvHandle(env_or_task, n_envs)
        self.n_envs = self.handle.n_envs
        self.task = self.handle.base_task
        self.dt = float(self.task.config.decision_s)   # simulated time per act() (action_repeat * dt_s)
        self.I_max = float(self.task.config.I_max_A)
        self.t_cycle = np.full(self.n_envs, -self.dt)   # s since the grip command, at the start of the step
        self._on_reset()
        return self

    def act(self, obs) -> np.ndarray:
        if self.handle is None:
            raise RuntimeError(f"{self.name}: call reset(env) before act(obs)")
        o = np.asarray(obs, dtype=float)
        single = o.ndim == 1
        o = o.reshape(-1, o.shape[-1]) if o.ndim else o.reshape(1, -1)
        if o.shape not in ((self.n_envs, N_OBS), (self.n_envs, N_OBS_MARKOV)):
            raise ValueError(f"{self.name}: expected obs of shape ({N_OBS},) or ({self.n_envs}, {N_OBS}) "
                             f"(or {N_OBS_MARKOV} columns with markov_observation), got {np.shape(obs)}")
        grip = o[:, OBS_GRIP] > 0.5
        holding = o[:, OBS_HOLDING] > 0.5
        phase = np.where(~grip, OPENING, np.where(holding, HOLDING, CLOSING))
        start = (phase == CLOSING) & (o[:, OBS_T_PHASE] == 0.0)
        self.t_cycle = np.where(start, 0.0, self.t_cycle + self.dt)
        current = np.asarray(self._current(o, phase, start), dtype=float).reshape(self.n_envs)
        action = np.clip(2.0 * current / self.I_max - 1.0, -1.0, 1.0).astype(np.float32).reshape(self.n_envs, 1)
        return action[0] if single else action

    def settings(self) -> dict[str, Any]:
        return {}

    def n_plans(self) -> int:
        """How many cycle plans this controller has made since :meth:`reset` (a controller
        that plans ahead, such as ``optimal``, overrides this and :meth:`plans_since`)."""
        return 0

    def plans_since(self, k: int) -> list[tuple[int, Any]]:
        """(sub-env index, plan) of every cycle plan after the first ``k`` since :meth:`reset`,
        in the order made; a plan has ``cycle_time_s``, its bound (``sma_grip_env.evaluation``
        keeps the evaluated episodes' plans and reports their bounds). None by default."""
        return []

    def describe(self) -> str:
        s = ", ".join(f"{k}={_fmt(v)}" for k, v in self.settings().items())
        return f"{type(self).__name__}({s})"

    # ------------------------------------------------------------------ for subclasses
    def per_env(self, value) -> np.ndarray:
        """A scalar or per-env parameter as an array of shape (n_envs,)."""
        a = np.asarray(value, dtype=float)
        if a.ndim == 0 or a.size == 1:
            return np.full(self.n_envs, float(a.reshape(-1)[0]))
        if a.shape != (self.n_envs,):
            raise ValueError(f"{self.name}: per-env parameter needs {self.n_envs} values, got shape {a.shape}")
        return a.copy()

    def current_for_env(self, current_A) -> np.ndarray:
        """``current_A`` (None = I_max) per env, checked against the env's I_max."""
        I = self.per_env(self.I_max if current_A is None else current_A)
        if np.any(I > self.I_max + 1e-12):
            raise ValueError(f"{self.name}: current_A {np.max(I):g} A exceeds the env's I_max {self.I_max:g} A")
        return I

    def _on_reset(self) -> None:
        pass

    def _current(self, obs: np.ndarray, phase: np.ndarray, start: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def check_param(name: str, value, lo: float = -np.inf, hi: float = np.inf, lo_open: bool = False):
    """Validate a scalar or per-env array parameter: finite and within [lo, hi]
    (``lo_open``: > lo). Returns a float or a float array."""
    a = np.asarray(value, dtype=float)
    if a.size == 0:
        raise ValueError(f"{name}: needs a value")
    bad = ~np.isfinite(a) | (a < lo) | (a > hi) | ((a == lo) if lo_open else False)
    if np.any(bad):
        rng = f"{'>' if lo_open else '>='} {lo:g}" if np.isfinite(lo) else "finite"
        rng += f" and <= {hi:g}" if np.isfinite(hi) else ""
        raise ValueError(f"{name}: must be {rng}, got {np.asarray(value).tolist()!r}")
    return float(a) if a.ndim == 0 else a.copy()


def pulse_current(I_A, on_fraction):
    """Constant current over a control step with the Joule heat of an on/off pulse that is
    on for ``on_fraction`` of the step: ``I * sqrt(f)`` (edges inside a step)."""
    return np.asarray(I_A, dtype=float) * np.sqrt(np.clip(on_fraction, 0.0, 1.0))


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
