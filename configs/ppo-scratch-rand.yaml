# PPO from scratch on SMAGrip-v0 with domain randomization (docs/ppo.md "Randomized"):
#   agents/train_ppo.py --config configs/ppo-scratch-rand.yaml --seed 0 --randomize \
#       --eval-episodes 64 --eval-every 25000 --reselect-episodes 256
# configs/ppo-scratch.yaml with twice the envs (32) and twice the batch (1024): 4,096 decisions
# per update from twice as many randomized wires (the same 4 minibatches per epoch), half the
# updates per decision.
# With 16 envs one seed in three completed 86 % of its randomized episodes; with 32 the last
# third of the run stays at 100 % on the periodic evaluation's 64 episodes (experiment log, Q).
SMAGrip-v0:
  n_envs: 32
  n_timesteps: !!float 1.5e6
  policy: MlpPolicy
  n_steps: 128
  batch_size: 1024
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
