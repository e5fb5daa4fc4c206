# @package _global_
# Anything end to end in under 2 minutes on a 2-core laptop.
profile_name: smoke
data:
  num_train: 200
  num_val: 50
  num_test: 50
trainer:
  max_epochs: 2
rl:
  total_timesteps: 4096
  n_steps: 64
  batch_size: 256
  n_epochs: 2
  learning_rate: 3.0e-4
  train_fraction: 1.0
  checkpoint_eval_every: 2048  # two checkpoint evaluations (at 2048 and 4096 agent-steps)
tracking:
  rerun_scenes: 2
