# PPO from scratch on SMAGrip-v0 (no demonstrations, no planner; docs/ppo.md "PPO from scratch"),
# same layout as configs/ppo.yaml:
#   agents/train_ppo.py --env-id SMAGrip-v0 --config configs/ppo-scratch.yaml --seed 0 [--randomize]
# configs/zoo/ppo.yml's SMAGrip-v0 entry (rl-baselines3-zoo) is generated from this one.
# The task options that make it learnable (same physics, same objective; the env docstring):
#   action_repeat 5       one decision per 100 ms (the physics still steps at dt_s = 20 ms)
#   markov_observation    + the flexures' relaxation angles, cycles left, time left
#   release_interlock     the release command cuts the current (zero is the optimum there)
# and on the agent's side gSDE exploration with a tanh-squashed action (Raffin et al. 2021):
# a clipped Gaussian drifts into "current always off" below -1, where it gets no gradient.
# Randomized: the same file with --randomize.
SMAGrip-v0:
  n_envs: 16
  n_timesteps: !!float 1.5e6
  policy: MlpPolicy
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  learning_rate_schedule: linear
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: true
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    log_std_init: -1.0
    squash_output: true
  algo_kwargs:
    use_sde: true
    sde_sample_freq: 4
  env_kwargs:
    action_repeat: 5
    markov_observation: true
    release_interlock: true
