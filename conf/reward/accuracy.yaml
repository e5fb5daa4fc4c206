# Weights tilted toward the goal term (reward_weights sweep).
w_goal: 0.8
w_smooth: 0.1
w_collision: 0.25
alpha: 0.6
goal_form: interpolated  # the paper's printed form: key (README, "Deviations")
goal_sigma: 2.0
smooth_form: penalty
