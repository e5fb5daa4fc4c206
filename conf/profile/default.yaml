# @package _global_
# Laptop scale: the whole study (dvc repro) within 90 minutes on 2 cores.
profile_name: default
data:
  num_train: 8000
  num_val: 1000
  num_test: 1000
trainer:
  max_epochs: 8
rl:
  train_fraction: 0.05
  total_timesteps: 200000
