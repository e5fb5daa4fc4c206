# Table 1 analogue on the dense-interaction synthetic preset (`data=synthetic_dense`: junctions, queues, merges),
# beside the default data's table1_main: the preset on which the scene-compatibility columns (collision_rate,
# overlap_rate) can discriminate. The paper column is context, as in table1_main.
name: main_table_dense
title: "Table 1 (analogue) on the dense-interaction preset: all predictors on the same val split"
experiment: main_table_dense
report: table1_main_dense
command: python -m hybrid.train -m ablation=main_table_dense
columns: [minADE, minFDE, MR, DAC, brier_minFDE, collision_rate, overlap_rate, feasible_rate]
rows:
  - {key: cv, label: Constant velocity}
  - {key: lane_follow, label: Lane-following}
  - {key: dl, label: DL only (decoder trajectories)}
  - {key: dl_spline, label: DL key positions + spline}
  - key: hybrid
    label: Hybrid DL + RL (the paper's)
    paper: {minADE: 0.8046, minFDE: 1.2461, MR: 0.1392, DAC: 0.9905}
