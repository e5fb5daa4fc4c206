# R_total = w1·R_goal + w2·R_smooth + w3·R_collision (the weights: the paper's), mixed α·own + (1−α)·sub-scene mean
# (Eq. 5's form). α = 0.6 is our choice: the paper gives α only in words ("a slight bias toward" the own reward).
weights:  # reward.weights.<term>, by the names of hybrid/rl/reward.py TERMS
  goal: 0.6
  smooth: 0.1
  collision: 0.5
# alpha (0.6), goal_form (interpolated; the paper's printed form is `key`, README "Deviations") and goal_sigma
# (2 m, our choice: the paper prints the heat map as a standard normal, without a width in metres) are
# RewardConfig's defaults (hybrid/rl/config.py)
