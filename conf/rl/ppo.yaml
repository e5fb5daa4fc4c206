# PPO (Stable-Baselines3): RLConfig's defaults (hybrid/rl/config.py); the paper's values are in profile/paper.yaml.
device: cpu
# lean: our own minibatch loop (hybrid/rl/ppo.py, the same math as SB3's PPO.train, less Python) | sb3: SB3's
update: lean
precision: fp32  # fp32 | bf16 (autocast on the update; README "Deviations")
# a deterministic rollout of the current policy on the first checkpoint_eval_scenes val scenes every this many
# agent-steps (MLflow metric checkpoint_val_minADE; 0: none); 10000 gives 8 at profile=default
checkpoint_eval_every: 10000
