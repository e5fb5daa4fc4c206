# Weights tilted toward the collision term (reward_weights sweep).
weights:  # reward.weights.<term>, by the names of hybrid/rl/reward.py TERMS
  goal: 0.4
  smooth: 0.1
  collision: 1.0
alpha: 0.6
goal_form: interpolated  # the paper's printed form: key (README, "Deviations")
goal_sigma: 2.0
smooth_form: penalty
