# Table 1 analogue on the dense-interaction synthetic preset (`data=synthetic_dense`: junctions, queues, merges),
# beside the default data's table1_main, with the same rows, columns and claims. The paper column is context, as
# in table1_main.
name: main_table_dense
title: "Table 1 (analogue) on the dense-interaction preset: all predictors on the same val split"
experiment: main_table_dense
report: table1_main_dense
command: python -m hybrid.train -m ablation=main_table_dense
data_variant: "its dense-interaction preset, `data=synthetic_dense`"
paper_source: {data: av1, split: test, label: AV1 test}
columns: [minADE, minFDE, MR, DAC, DAC_all, brier_minFDE, collision_rate, overlap_rate, feasible_rate]
rows:
  - {key: cv, label: Constant velocity}
  - {key: lane_follow, label: Lane-following}
  - {key: dl, label: DL only (decoder trajectories)}
  - {key: dl_spline, label: DL key positions + spline}
  - {key: dl_tracker, label: DL key positions + kinematic tracker}
  - {key: dl_nocalib_spline, label: DL key positions without calibration + spline}
  - key: hybrid
    label: Hybrid DL + RL (the paper's)
    paper: {minADE: 0.8046, minFDE: 1.2461, MR: 0.1392, DAC: 0.9905}
  - {key: hybrid_residual, label: "Hybrid DL + RL, residual on the tracker, spline path (our variant)"}
claims:
  - {claim: "Dense preset: Hybrid improves DAC over DL-only (focal agent, every mode)", better: hybrid, worse: dl, metric: DAC}
  - {claim: "Dense preset: Hybrid improves scene compatibility (collision rate) over DL-only", better: hybrid, worse: dl,
     metric: collision_rate}
  - {claim: "Dense preset: Hybrid improves scene compatibility (overlap rate) over DL-only", better: hybrid, worse: dl,
     metric: overlap_rate}
  - {claim: "Dense preset: Hybrid: the learned RL stage beats a non-learned tracker on the same DL key positions", better: hybrid,
     worse: dl_tracker, metric: minADE}
  - {claim: "Dense preset: DL (our check): the DL stage beats constant velocity", better: dl, worse: cv, metric: minFDE}
  - {claim: "Dense preset: Hybrid (our check): the RL stage lowers the collision rate against the spline through the same DL
       key positions", better: hybrid, worse: dl_spline, metric: collision_rate}
  - {claim: "Dense preset: Hybrid, residual variant (ours): improves DAC over DL-only", better: hybrid_residual, worse: dl,
     metric: DAC}
  - {claim: "Dense preset: Hybrid, residual variant (ours): improves scene compatibility (collision rate) over DL-only",
     better: hybrid_residual, worse: dl, metric: collision_rate}
  - {claim: "Dense preset: Hybrid, residual variant (ours): the learned correction beats the tracker it corrects on the same DL
       key positions", better: hybrid_residual, worse: dl_tracker, metric: minADE}
  - {claim: "Dense preset: Hybrid, residual variant (our check): beats the spline through the same DL key positions",
     better: hybrid_residual, worse: dl_spline, metric: minFDE}
  - {claim: "Dense preset: Hybrid, residual variant (our check): the RL stage lowers the collision rate against the spline
       through the same DL key positions", better: hybrid_residual, worse: dl_spline, metric: collision_rate}
  - {claim: "Dense preset: Hybrid, residual variant (our check): the residual action improves on the paper's hybrid",
     better: hybrid_residual, worse: hybrid, metric: minADE}
