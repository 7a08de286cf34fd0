"""sma-grip-env: a Gymnasium environment of a shape-memory-alloy coil actuated compliant finger.

Importing the package registers the environments:

* ``SMAGrip-v0`` — the default (chapter 5, calibrated) preset;
* ``SMAGripThesis-v0`` — the ``thesis`` preset (chapter 4 simulation).

Both have a native vectorized form (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).

The time limit is the env's own: it truncates after ``max_episode_s`` of simulated time,
whatever ``dt_s`` (no ``max_episode_steps`` is registered, so ``gymnasium.make`` adds no
``TimeLimit`` of a step count fixed at registration; pass ``max_episode_steps=`` to add one).
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

for _id, _preset in (("SMAGrip-v0", "default"), ("SMAGripThesis-v0", "thesis")):
    if _id not in registry:
        register(
            id=_id,
            entry_point="sma_grip_env.envs.grip_env:SMAGripEnv",
            vector_entry_point="sma_grip_env.envs.vector_env:SMAGripVectorEnv",
            kwargs={"preset": _preset},
        )
