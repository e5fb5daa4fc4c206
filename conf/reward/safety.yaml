# Weights tilted toward the collision term (reward_weights sweep).
w_goal: 0.4
w_smooth: 0.1
w_collision: 1.0
alpha: 0.6
goal_form: interpolated  # the paper's printed form: key (README, "Deviations")
goal_sigma: 2.0
smooth_form: penalty
