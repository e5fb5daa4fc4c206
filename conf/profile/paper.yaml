# @package _global_
# The paper's settings (Sec. IV-B): for GPU machines.
profile_name: paper
data:
  num_train: 160000
  num_val: 20000
  num_test: 20000
model:
  num_local_layers: 1
  num_temporal_layers: 3
  num_global_layers: 3
trainer:
  max_epochs: 64
  batch_size: 32
  # HiVT's optimiser: AdamW, lr 5e-4, weight decay 1e-4 on every weight matrix, cosine decay, no warm-up
  lr: 5.0e-4
  weight_decay: 1.0e-4
  warmup_fraction: 0.0
rl:
  train_fraction: 0.01
  learning_rate: 1.0e-4
  n_steps: 512
  num_envs: 16  # buffer 512 × 16 = 8192 (the paper prints 8092)
  batch_size: 1024
  gamma: 0.95
  gae_lambda: 0.97
  clip_range: 0.2
