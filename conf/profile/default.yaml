# @package _global_
# Laptop scale: `python -m hybrid.train` (DL + RL + every reference row) in about 20 minutes on 2 cores.
profile_name: default
data:
  num_train: 8000
  num_val: 1000
  num_test: 1000
trainer:
  max_epochs: 3
rl:
  train_fraction: 0.05
  total_timesteps: 100000
  # shorter rollouts than the paper's 512 × 16 slots, so a CPU budget of 100k steps still holds ~50 updates
  n_steps: 64
  num_envs: 32
  batch_size: 512
  n_epochs: 4
  learning_rate: 3.0e-4
