args:
  env_id: SMAGrip-v0
  config: configs/ppo-scratch-rand.yaml
  seed: 0
  total_timesteps: 0
  randomize: true
  run_name: ppo-default-rand
  runs_dir: runs
  eval_every: 25000
  eval_episodes: 64
  checkpoint_every: 250000
  reselect_episodes: 256
  reselect_top: 8
  tensorboard: false
  progress: false
  torch_threads: 1
  bc_from: ''
  bc_margin_s: 0.0
  bc_episodes: 16
  bc_epochs: 300
  value_warmup_steps: 100000
  freeze_normalization: false
env_id: SMAGrip-v0
env_kwargs:
  preset: default
  action_repeat: 5
  markov_observation: true
  release_interlock: true
  reward:
    shaping: 1.0
    shaping_thermal: 1.0
    shaping_gamma: 0.998
  randomization: true
hyperparameters:
  n_envs: 32
  n_timesteps: 1500000.0
  policy: MlpPolicy
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.95
  learning_rate: 0.0003
  learning_rate_schedule: linear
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
    log_std_init: -1.0
    squash_output: true
  env_kwargs:
    action_repeat: 5
    markov_observation: true
    release_interlock: true
  warm_start: {}
  algo: PPO
  algo_kwargs:
    use_sde: true
    sde_sample_freq: 4
total_timesteps: 1500000
wall_time_s: 1478.7
reselection:
  episodes: 256
  seed: 20000
  candidates: 8
  best:
    timesteps: 1425024
    cycle_time_s_mean: 23.392864583332926
    overheat_episodes: 0
    success_rate: 1.0
    cycles: 768
    episodes: 256
    periodic_success_rate: 1.0
    periodic_cycle_time_s_mean: 24.55531249999957
