# PPO (Stable-Baselines3). The paper's values are in profile/paper.yaml.
train_fraction: 0.01
gamma: 0.95
gae_lambda: 0.97
clip_range: 0.2
learning_rate: 1.0e-4
device: cpu
# lean: our own minibatch loop (hybrid/rl/ppo.py, the same math as SB3's PPO.train, less Python) | sb3: SB3's
update: lean
precision: fp32  # fp32 | bf16 (autocast on the update; README "Deviations")
# a deterministic rollout of the current policy on the first checkpoint_eval_scenes val scenes every this many
# agent-steps (MLflow metric checkpoint_val_minADE; 0: none); 10000 gives 8 at profile=default
checkpoint_eval_every: 10000
checkpoint_eval_scenes: 50
