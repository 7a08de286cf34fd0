# Ray Tune search space of agents/sweep.py (docs/scaling.md): PPO from scratch
# (configs/ppo-scratch.yaml), 3 seeds x 2 learning rates = 6 trials, short runs (40k steps,
# an evaluation every 10k) with ASHA stopping the worse half at 20k steps:
#   .venv/bin/python agents/sweep.py --space configs/sweep.yaml
name: sweep-ppo-scratch
env_id: SMAGrip-v0
base_config: configs/ppo-scratch.yaml
args:                       # train_ppo.Args of every trial
  total_timesteps: 40000
  eval_every: 10000
  eval_episodes: 4
  checkpoint_every: 1000000
  bc_from: none
space:                      # args.* / hp.* (hyperparameters) / env.* (env_kwargs)
  args.seed: {grid: [0, 1, 2]}
  hp.learning_rate: {grid: [1.0e-4, 3.0e-4]}
num_samples: 1
scheduler:
  asha: {grace_period: 20000, reduction_factor: 2}
