# R_total = w1·R_goal + w2·R_smooth + w3·R_collision, mixed α·own + (1−α)·sub-scene mean (paper, Eq. 5).
w_goal: 0.6
w_smooth: 0.1
w_collision: 0.5
alpha: 0.6
goal_form: interpolated  # the paper's printed form: key (README, "Deviations")
goal_sigma: 2.0
smooth_form: penalty
