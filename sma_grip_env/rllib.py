"""``SMAGrip-v0`` under RLlib (new API stack: RLModule, Learner, EnvRunners; docs/scaling.md).

::

    from sma_grip_env.rllib import ppo_config, register

    register()                                   # tune.register_env("SMAGrip-v0", ...)
    config = ppo_config(num_env_runners=2, env_config={"n_cycles": 1})
    algo = config.build_algo()
    for _ in range(3):
        result = algo.train()
    algo.stop()

:func:`register` registers the env with RLlib's registry (``ray.tune.register_env``) under
its Gymnasium id; the creator imports this package in each EnvRunner process and returns
``gymnasium.make("SMAGrip-v0", **env_config)`` (``env_config``: the env's keyword
arguments, e.g. ``preset``, ``randomization``, ``n_cycles``).

Vectorization: each EnvRunner steps ``num_envs_per_env_runner`` copies of the single env
through Gymnasium's ``SyncVectorEnv`` (``gym_env_vectorize_mode="sync"``). The native
vector env (``SMAGripVectorEnv``, one batched numba state) is not used: it resets a
finished sub-env within the same step (``AutoresetMode.SAME_STEP``, the final observation
in ``info["final_obs"]``), while RLlib's ``SingleAgentEnvRunner`` assumes Gymnasium's
default ``NEXT_STEP`` mode (the observation returned with ``terminated``/``truncated`` is
the episode's last; the next step's is the new episode's first). Through
``VECTOR_ENTRY_POINT`` RLlib would store the new episode's first observation as the old
one's last (wrong value bootstrap at every truncation) and drop the first transition of
every new episode, silently. What RLlib does support here: continuous actions (a diagonal
Gaussian on the Box(-1, 1) action), the float32 observation, truncation by the env's own
time limit, several env runners (processes) each with several envs, ``env_config``
(presets, randomization), checkpoints (``algo.save``) and Tune.
"""

from __future__ import annotations

from typing import Any

ENV_ID = "SMAGrip-v0"


def make_env(env_config: Any = None):
    """RLlib's env creator: ``gymnasium.make("SMAGrip-v0", **env_config)``."""
    import gymnasium as gym

    import sma_grip_env  # noqa: F401 - registers the Gymnasium ids in this (EnvRunner) process

    return gym.make(f"sma_grip_env:{ENV_ID}", **dict(env_config or {}))


def register(name: str = ENV_ID) -> str:
    """Register :func:`make_env` with RLlib under ``name`` (idempotent); returns ``name``."""
    from ray.tune.registry import register_env

    register_env(name, make_env)
    return name


def ppo_config(*, num_env_runners: int = 2, num_envs_per_env_runner: int = 1, env_config: dict | None = None,
               train_batch_size: int = 4000, minibatch_size: int = 128, num_epochs: int = 10, lr: float = 3e-4,
               gamma: float = 0.99, rollout_fragment_length: int | str = "auto", seed: int | None = 0):
    """A ``PPOConfig`` on the new API stack for :data:`ENV_ID` (registered by :func:`register`)."""
    from ray.rllib.algorithms.ppo import PPOConfig

    return (PPOConfig()
            .environment(ENV_ID, env_config=dict(env_config or {}))
            .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=num_envs_per_env_runner,
                         gym_env_vectorize_mode="sync", rollout_fragment_length=rollout_fragment_length)
            .training(train_batch_size_per_learner=train_batch_size, minibatch_size=minibatch_size,
                      num_epochs=num_epochs, lr=lr, gamma=gamma)
            .debugging(seed=seed))
