# @package _global_
# Laptop scale: `dvc repro` (14 DL + 29 RL trainings and every table, three jobs at a time) is sized for about
# 100 minutes on 2 cores; `python -m hybrid.train` runs one DL + one RL training and every reference row. Every
# row is scored on 1000 val scenes: 250 cannot resolve the 2-3% differences the paper's claims are about.
profile_name: default
data:
  num_train: 6000
  num_val: 1000
  num_test: 250
trainer:
  # one pass over 6000 scenes in minibatches of 16: on a CPU budget the number of optimizer steps is what
  # counts (2000 scenes x 3 epochs at batch 32, the same compute, reached minFDE 3.25 against 3.02)
  max_epochs: 1
  batch_size: 16
rl:
  train_fraction: 0.05
  total_timesteps: 80000
  # a CPU-sized buffer (32 steps × 64 slots = 2048) and the paper's 5 epochs, in 256-sample minibatches:
  # 40 optimizer steps per update. Vanilla PPO needs them (val minADE 2.67 with 2 epochs, 1.99 with 5;
  # vanilla_kin, seed 0); the Transformer policy learns with either (1.22, 1.14), and 128-sample minibatches
  # (1.00) cost it about 1.5× the update time
  n_steps: 32
  num_envs: 64
  batch_size: 256
  n_epochs: 5
  learning_rate: 3.0e-4
  # the untrained policy's check (split val_untrained) on the first 250 val scenes: its effects are 0.9-1.8 m
  # against a detectable 0.2-0.4 m on 1000 scenes, and its 1000-scene rollouts were about an eighth of the study
  untrained_eval_scenes: 250
