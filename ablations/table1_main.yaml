# Table 1 analogue: every predictor on the same val split. The paper's Table 1 is the Argoverse 1 *test*
# leaderboard (its "Ours" row); our rows run on the configured data's val split, so the paper column is context,
# not a like-for-like target.
name: main_table
title: "Table 1 (analogue): all predictors on the same val split"
experiment: main_table
report: table1_main
command: python -m hybrid.train -m ablation=main_table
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
  - {claim: "Hybrid improves DAC over DL-only (focal agent, every mode)", better: hybrid, worse: dl, metric: DAC}
  - {claim: "Hybrid improves scene compatibility (collision rate) over DL-only", better: hybrid, worse: dl,
     metric: collision_rate}
  - {claim: "Hybrid improves scene compatibility (overlap rate) over DL-only", better: hybrid, worse: dl,
     metric: overlap_rate}
  - {claim: "Hybrid: the learned RL stage beats a non-learned tracker on the same DL key positions", better: hybrid,
     worse: dl_tracker, metric: minADE}
  - {claim: "DL (our check): the DL stage beats constant velocity", better: dl, worse: cv, metric: minFDE}
  - {claim: "Hybrid (our check): the RL stage lowers the collision rate against the spline through the same DL
       key positions", better: hybrid, worse: dl_spline, metric: collision_rate}
  - {claim: "Hybrid, residual variant (ours): improves DAC over DL-only", better: hybrid_residual, worse: dl,
     metric: DAC}
  - {claim: "Hybrid, residual variant (ours): improves scene compatibility (collision rate) over DL-only",
     better: hybrid_residual, worse: dl, metric: collision_rate}
  - {claim: "Hybrid, residual variant (ours): the learned correction beats the tracker it corrects on the same DL
       key positions", better: hybrid_residual, worse: dl_tracker, metric: minADE}
  - {claim: "Hybrid, residual variant (our check): beats the spline through the same DL key positions",
     better: hybrid_residual, worse: dl_spline, metric: minFDE}
  - {claim: "Hybrid, residual variant (our check): the RL stage lowers the collision rate against the spline
       through the same DL key positions", better: hybrid_residual, worse: dl_spline, metric: collision_rate}
  - {claim: "Hybrid, residual variant (our check): the residual action improves on the paper's hybrid",
     better: hybrid_residual, worse: hybrid, metric: minADE}
