# Not a table of the paper: the paper's hybrid (Table 1's protocol: calibrated DL key positions, the paper's direct
# action) on the policy trained with the goal heat map's σ = 0.5 m, the width that makes Table 3's policy most
# precise (reports/goal_width.md). The main table's hybrid uses our σ = 2 m; its numbers stand in
# reports/table1_main.md (the same DL stage, seeds and val scenes, so the rows are comparable side by side).
name: hybrid_goal_width
title: "The hybrid on the σ = 0.5 m policy (Table 1 protocol: calibrated DL key positions, the paper's direct action)"
experiment: hybrid_goal_width
report: hybrid_goal_width
command: python -m hybrid.train -m ablation=hybrid_goal_width
columns: [minADE, minFDE, MR, DAC, brier_minFDE, collision_rate, overlap_rate, feasible_rate, goal_reach_rate]
rows:
  - {key: dl, label: DL only (decoder trajectories)}
  - {key: dl_spline, label: DL key positions + spline}
  - {key: hybrid, label: "Hybrid DL + RL, the paper's direct action, σ = 0.5 m (ours)"}
claims:
  - {claim: "Hybrid at σ = 0.5 m (our check): improves DAC over DL-only (focal agent, every mode)", better: hybrid,
     worse: dl, metric: DAC}
  - {claim: "Hybrid at σ = 0.5 m (our check): improves scene compatibility (collision rate) over DL-only",
     better: hybrid, worse: dl, metric: collision_rate}
  - {claim: "Hybrid at σ = 0.5 m (our check): beats the spline through the same DL key positions", better: hybrid,
     worse: dl_spline, metric: minFDE}
  - {claim: "Hybrid at σ = 0.5 m (our check): beats the spline through the same DL key positions on minADE",
     better: hybrid, worse: dl_spline, metric: minADE}
