# PPO (Stable-Baselines3). The paper's values are in profile/paper.yaml.
train_fraction: 0.01
gamma: 0.95
gae_lambda: 0.97
clip_range: 0.2
learning_rate: 1.0e-4
key_steps: ${model.key_steps}
