# Ray Tune search space of agents/sweep.py (docs/scaling.md): PPO fine-tuning of a
# behaviour clone of the tuned thermostat (configs/ppo-scratch.yaml's hyperparameters),
# 3 seeds x 2 learning rates = 6 trials of 20k steps, an evaluation every 5k steps (the
# clone itself at step 0); ASHA stops the worse half at 10k steps:
#   .venv/bin/python agents/sweep.py --space configs/sweep.yaml
name: sweep-ppo-bc
env_id: SMAGrip-v0
base_config: configs/ppo-scratch.yaml
args:                       # train_ppo.Args of every trial
  total_timesteps: 20000
  eval_every: 5000
  eval_episodes: 4
  checkpoint_every: 1000000
  bc_from: thermostat-tuned
  bc_episodes: 4
  bc_epochs: 100
  value_warmup_steps: 0
  freeze_normalization: true
space:                      # args.* / hp.* (hyperparameters) / env.* (env_kwargs)
  args.seed: {grid: [0, 1, 2]}
  hp.learning_rate: {grid: [5.0e-5, 3.0e-4]}
num_samples: 1
scheduler:
  asha: {grace_period: 10000, reduction_factor: 2}
