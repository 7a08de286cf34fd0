"""``SMAGrip-v0`` trains under RLlib's PPO (new API stack, two EnvRunners) for a few
iterations on a local Ray (``num_cpus=2``: one per EnvRunner; the learner is in the driver)."""

from __future__ import annotations

import math

import pytest

pytestmark = pytest.mark.xdist_group("ray")   # one local Ray at a time (scripts/test.sh runs -n 2)

ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")


@pytest.mark.slow
def test_ppo_trains_with_two_env_runners():
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, LEARNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME

    from sma_grip_env.distributed import init_ray
    from sma_grip_env.rllib import ENV_ID, ppo_config, register

    assert register() == ENV_ID
    init_ray(num_cpus=2)   # ray.init(num_cpus=2, ...), workers at our niceness
    try:
        config = ppo_config(num_env_runners=2, num_envs_per_env_runner=2, env_config={"n_cycles": 1},
                            train_batch_size=400, minibatch_size=100, num_epochs=1, rollout_fragment_length=100)
        assert config.enable_rl_module_and_learner and config.enable_env_runner_and_connector_v2   # new API stack
        algo = config.build_algo()
        try:
            sampled = []
            for _ in range(3):
                result = algo.train()
                sampled.append(result[ENV_RUNNER_RESULTS][NUM_ENV_STEPS_SAMPLED_LIFETIME])
                loss = result[LEARNER_RESULTS]["default_policy"]["total_loss"]
                assert math.isfinite(loss)
            assert sampled[0] >= 400 and sampled[-1] >= 3 * 400 and sampled == sorted(sampled)
            assert algo.env_runner_group.num_healthy_remote_workers() == 2
            envs = algo.env_runner_group.foreach_env_runner(
                lambda r: (type(r.env.unwrapped).__name__, [type(e.unwrapped).__name__ for e in r.env.unwrapped.envs]),
                local_env_runner=False)
            assert envs == [("SyncVectorEnv", ["SMAGripEnv", "SMAGripEnv"])] * 2
        finally:
            algo.stop()
    finally:
        ray.shutdown()
