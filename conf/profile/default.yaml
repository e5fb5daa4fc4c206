# @package _global_
# Laptop scale, sized so that `dvc repro` (12 DL + 24 RL trainings and every table) fits in 90 minutes on
# 2 cores, and `python -m hybrid.train` (one DL + one RL training + every reference row) in about 7.
profile_name: default
data:
  num_train: 6000
  num_val: 250
  num_test: 250
trainer:
  # one pass over 6000 scenes in minibatches of 16: on a CPU budget the number of optimizer steps is what
  # counts (2000 scenes x 3 epochs at batch 32, the same compute, reached minFDE 3.25 against 3.02)
  max_epochs: 1
  batch_size: 16
rl:
  train_fraction: 0.05
  total_timesteps: 80000
  # a CPU-sized buffer (32 steps × 64 slots = 2048) and 2 epochs of 256-sample minibatches: 16 optimizer
  # steps per update at 40% of the update cost of the paper's 5 epochs (1024-sample minibatches, 4 steps
  # per update, trained worse than the untrained policy at this budget)
  n_steps: 32
  num_envs: 64
  batch_size: 256
  n_epochs: 2
  learning_rate: 3.0e-4
