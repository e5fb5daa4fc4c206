# Weights tilted toward the goal term (reward_weights sweep); the rest is RewardConfig's defaults, as in paper.yaml.
weights:  # reward.weights.<term>, by the names of hybrid/rl/reward.py TERMS
  goal: 0.8
  smooth: 0.1
  collision: 0.25
