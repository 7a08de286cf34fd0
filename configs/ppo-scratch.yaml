# PPO from scratch on SMAGrip-v0 (docs/ppo.md: plateaus near 20 s per cycle, 1.4x optimal),
# same layout as configs/ppo.yaml:
#   agents/train_ppo.py --env-id SMAGrip-v0 --config configs/ppo-scratch.yaml --seed 0
# configs/zoo/ppo.yml's SMAGrip-v0 entry (rl-baselines3-zoo) is generated from this one.
SMAGrip-v0:
  n_envs: 16
  n_timesteps: !!float 1.5e6
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: true
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    log_std_init: -0.5
  env_kwargs: {}
