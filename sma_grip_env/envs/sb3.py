"""Adapter that lets stable-baselines3 train on :class:`SMAGripVectorEnv` as a ``VecEnv``.

SB3 cannot consume a Gymnasium ``VectorEnv``. SB3's ``VecEnv`` contract is the same as
our SAME_STEP autoreset: done sub-envs are reset inside ``step_wait`` and the last
observation goes to ``infos[i]["terminal_observation"]``; ``infos[i]["TimeLimit.truncated"]``
marks truncations (so PPO bootstraps them), and ``infos[i]["episode"] = {"r", "l", "t"}``
feeds SB3's episode statistics like its ``Monitor`` wrapper would.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector_env import SMAGripVectorEnv


class SB3VecEnv(VecEnv):
    """``VecEnv`` view of a :class:`SMAGripVectorEnv` (pass an instance or its kwargs)."""

    def __init__(self, venv: SMAGripVectorEnv | None = None, num_envs: int = 1, **kwargs: Any) -> None:
        self.venv = venv if venv is not None else SMAGripVectorEnv(num_envs=num_envs, **kwargs)
        self._actions: np.ndarray | None = None
        self._t0 = time.time()
        self._repeat = self.venv.config.action_repeat   # episode_steps counts physics steps
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)

    def reset(self):
        seeds = self._seeds
        seed = seeds if any(s is not None for s in seeds) else None
        options = self._options[0] if self._options and self._options[0] else None
        obs, _ = self.venv.reset(seed=seed, options=options)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{"cost": float(info["cost"][i])} for i in range(self.num_envs)]
        if "cycle" in info:
            for i in np.nonzero(info["_cycle"])[0]:
                infos[i]["cycle"] = {k: float(v[i]) for k, v in info["cycle"].items() if not k.startswith("_")}
        for i in np.nonzero(dones)[0]:
            fi = info["final_info"]
            ep = {k: v[i] for k, v in fi["episode_metrics"].items() if not k.startswith("_")}
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos[i]["episode_metrics"] = ep
            infos[i]["episode"] = {"r": float(ep["episode_return"]), "l": -(-int(ep["episode_steps"]) // self._repeat),
                                   "t": round(time.time() - self._t0, 6)}
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        fn = getattr(self.venv, method_name)
        return [fn(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.venv.render()]
