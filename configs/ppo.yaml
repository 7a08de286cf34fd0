# PPO hyperparameters keyed by env id, for agents/train_ppo.py (PPOConfig; unknown keys are
# errors). Not a file for rl-baselines3-zoo (warm_start and the activation names are ours):
# configs/zoo/ppo.yml is the zoo's version, generated from this file and ppo-scratch.yaml by
# agents/make_zoo_config.py (re-run it after editing; a test checks they agree).
SMAGrip-v0:
  # The shipped policy (runs/ppo-default, docs/ppo.md): behaviour cloning of the optimal
  # planner with a 20 ms longer pulse (warm_start), then PPO; reproduced by
  #   agents/train_ppo.py --env-id SMAGrip-v0 --seed 0
  # Small exploration noise and learning rate: the clone is already near the optimum, and
  # the policy drifts away from it after ~300k steps (docs/ppo.md). PPO from scratch:
  # configs/ppo-scratch.yaml (or --bc-from none).
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.95
  learning_rate: !!float 5e-5
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: true
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    log_std_init: -2.0
  env_kwargs: {}
  warm_start:
    controller: optimal
    margin_s: 0.02
    episodes: 16
    epochs: 300
    value_warmup_steps: !!float 1e5
    freeze_normalization: true

SMAGripThesis-v0:
  n_envs: 16
  n_timesteps: !!float 2e6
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
    log_std_init: -1.0
  env_kwargs: {}
