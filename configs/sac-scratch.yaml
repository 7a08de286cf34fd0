# SAC from scratch on SMAGrip-v0 (the second algorithm of docs/ppo.md "PPO from scratch"),
# the same task options as configs/ppo-scratch.yaml (action_repeat 5, markov_observation,
# release_interlock); SAC's tanh-squashed Gaussian has no dead zone of its own.
#   agents/train_ppo.py --env-id SMAGrip-v0 --config configs/sac-scratch.yaml --seed 0
SMAGrip-v0:
  algo: SAC
  n_envs: 4
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  batch_size: 256
  gamma: 0.99
  learning_rate: !!float 3e-4
  normalize: true
  policy_kwargs:
    net_arch: [128, 128]
    activation_fn: relu
  algo_kwargs:
    buffer_size: 200000
    learning_starts: 2000
    train_freq: 1
    gradient_steps: 1
    tau: 0.005
  env_kwargs:
    action_repeat: 5
    markov_observation: true
    release_interlock: true
