"""The RL stage: sub-scenes, a batched kinematic multi-agent env and PPO policies."""
