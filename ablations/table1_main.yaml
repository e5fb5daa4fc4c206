# Table 1 analogue: every predictor on the same val split. The paper's Table 1 is the Argoverse 1 *test*
# leaderboard (its "Ours" row); our rows run on the configured data's val split, so the paper column is context,
# not a like-for-like target.
name: main_table
title: "Table 1 (analogue): all predictors on the same val split"
experiment: main_table
report: table1_main
command: python -m hybrid.train -m ablation=main_table
columns: [minADE, minFDE, MR, DAC, brier_minFDE, collision_rate, feasible_rate]
rows:
  - {key: cv, label: Constant velocity}
  - {key: lane_follow, label: Lane-following}
  - {key: dl, label: DL only (decoder trajectories)}
  - {key: dl_spline, label: DL key positions + spline}
  - {key: dl_tracker, label: DL key positions + kinematic tracker}
  - key: hybrid
    label: Hybrid DL + RL (the paper's)
    paper: {minADE: 0.8046, minFDE: 1.2461, MR: 0.1392, DAC: 0.9905}
