"""Safety-Gymnasium's step convention for SMAGrip: ``(obs, reward, cost, terminated, truncated, info)``.

The env already reports the constraint signal the Safety-Gymnasium way, as
``info["cost"]`` (1.0 on every step with the wire above T_max, else 0.0). Safe-RL code
written against Safety-Gymnasium's own step API expects the cost as the third element of a
6-tuple instead. ``safety_gymnasium`` 1.0 itself cannot be installed beside Gymnasium >= 1.0
(it pins gymnasium 0.28.1), so its ``Gymnasium2SafetyGymnasium`` conversion is not available;
these wrappers do the same for the single env and the native vector env::

    >>> import gymnasium as gym, sma_grip_env
    >>> from sma_grip_env.envs.safety import SafetyGymnasiumStep
    >>> env = SafetyGymnasiumStep(gym.make("sma_grip_env:SMAGrip-v0"))
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, cost, terminated, truncated, info = env.step(env.action_space.high)
    >>> cost, bool(cost == info["cost"])
    (0.0, True)

Clients: code that calls ``safety_gymnasium.make(...)`` and unpacks six values — SafePO's
algorithms and OmniSafe's ``safety_gymnasium_env`` adapter (for OmniSafe, a custom
``CMDP`` around :class:`SafetyGymnasiumStep`) — takes these in place of a Safety-Gymnasium
env. Libraries that read ``info["cost"]`` (FSRL on Tianshou, or any Gymnasium loop) need no
wrapper.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorWrapper


class SafetyGymnasiumStep(gym.Wrapper):
    """``step`` returns ``(obs, reward, cost, terminated, truncated, info)``; ``cost`` is
    ``info["cost"]`` (a float; ``info`` keeps it too). ``reset`` is unchanged."""

    def step(self, action: Any):  # type: ignore[override]
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, float(info["cost"]), terminated, truncated, info


class SafetyGymnasiumVectorStep(VectorWrapper):
    """The same for a vector env (e.g. ``gymnasium.make_vec(..., vectorization_mode=
    "vector_entry_point")``): ``cost`` is the float64 array ``info["cost"]``, one per sub-env."""

    def step(self, actions: Any):  # type: ignore[override]
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return obs, reward, np.asarray(info["cost"], dtype=np.float64), terminated, truncated, info
