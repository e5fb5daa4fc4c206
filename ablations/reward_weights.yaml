# Not a table of the paper: the reward weights (w1 goal, w2 smooth, w3 collision) and the own-vs-mean mix α.
# The paper states w = 0.6/0.1/0.5 and "a slight bias toward" the agent's own reward.
name: reward_weights
title: "Reward weights and the own-vs-sub-scene mix α (accuracy against collision rate)"
experiment: reward_weights
report: reward_weights
command: python -m hybrid.train -m ablation=reward_weights
columns: [minADE, minFDE, MR, collision_rate, feasible_rate, goal_reach_rate]
rows_from_runs: true   # the grid's rows are whatever `row` tags the sweep logged, e.g. w0.6-0.1-0.5_a0.6
