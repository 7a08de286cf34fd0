args:
  env_id: SMAGrip-v0
  config: configs/ppo-scratch.yaml
  seed: 0
  total_timesteps: 0
  randomize: true
  run_name: ppo-default-rand
  runs_dir: runs
  eval_every: 50000
  eval_episodes: 16
  checkpoint_every: 250000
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
  release_interlock: true
  markov_observation: true
  reward:
    shaping: 1.0
    shaping_thermal: 1.0
    shaping_gamma: 0.998
  randomization: true
hyperparameters:
  n_envs: 16
  n_timesteps: 1500000.0
  policy: MlpPolicy
  n_steps: 128
  batch_size: 512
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
    release_interlock: true
    markov_observation: true
  warm_start: {}
  algo: PPO
  algo_kwargs:
    use_sde: true
    sde_sample_freq: 4
total_timesteps: 1500000
note: trained as run 'MR0' of docs/ppo.md's experiment log (--randomize) from a copy
  of configs/ppo-scratch.yaml with the same settings (args.config and runs_dir rewritten
  to the repository's names); stopped at 1.3M of its 1.5M decisions, the best checkpoint
  is at 550k
