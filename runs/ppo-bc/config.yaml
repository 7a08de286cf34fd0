args:
  env_id: SMAGrip-v0
  config: configs/ppo.yaml
  seed: 0
  total_timesteps: 0
  randomize: false
  run_name: ''
  runs_dir: runs
  eval_every: 50000
  eval_episodes: 16
  checkpoint_every: 250000
  tensorboard: false
  progress: true
  torch_threads: 1
  bc_from: optimal
  bc_margin_s: 0.02
  bc_episodes: 16
  bc_epochs: 300
  value_warmup_steps: 100000
  freeze_normalization: true
env_id: SMAGrip-v0
env_kwargs:
  preset: default
  reward:
    shaping: 1.0
    shaping_thermal: 1.0
    shaping_gamma: 0.998
hyperparameters:
  n_envs: 16
  n_timesteps: 300000.0
  policy: MlpPolicy
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.95
  learning_rate: 5.0e-05
  learning_rate_schedule: constant
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: true
  policy_kwargs:
    net_arch:
    - 64
    - 64
    activation_fn: tanh
    log_std_init: -2.0
  env_kwargs: {}
  warm_start:
    controller: optimal
    margin_s: 0.02
    episodes: 16
    epochs: 300
    value_warmup_steps: 100000.0
    freeze_normalization: true
total_timesteps: 300000
behaviour_cloning:
  samples: 51328
  mse: 0.000194986118003726
  seconds: 123.1
wall_time_s: 188.7
