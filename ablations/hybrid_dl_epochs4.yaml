# Not a table of the paper: Table 1's protocol (calibrated DL key positions) with the DL stage trained four epochs,
# and the hybrid on the residual policy (README "Deviations"), beside the DL rows it refines and the tracker it
# corrects, all from one DL stage per seed. The RL issue's hybrid targets: minADE and minFDE within 2% of DL keys +
# spline, feasible >= 0.95, DAC >= DL keys + spline, collision and overlap <= DL-only. Beside them the two-seed DL
# ensemble (README "Deviations"), whose member 0 is this table's DL stage: the DL issue's DL-only target.
name: hybrid_dl_epochs4
title: "The residual hybrid on the DL stage at four epochs (Table 1 protocol: calibrated DL key positions)"
experiment: hybrid_dl_epochs4
report: hybrid_dl_epochs4
command: python -m hybrid.train -m ablation=hybrid_dl_epochs4
columns: [minADE, minFDE, MR, DAC, brier_minFDE, collision_rate, overlap_rate, feasible_rate, goal_reach_rate]
rows:
  - {key: dl, label: "DL only (decoder trajectories), 4 epochs"}
  - {key: dl_spline, label: "DL key positions + spline, 4 epochs"}
  - {key: dl_tracker, label: "DL key positions + kinematic tracker, 4 epochs"}
  - {key: hybrid_residual, label: "Hybrid DL + RL, residual on the tracker, spline path (our variant), 4 epochs"}
  - {key: dl_ensemble, label: "DL only, ensemble of two seeds (our variant), 4 epochs"}
claims:
  - {claim: "Residual hybrid at 4 DL epochs (our check): improves DAC over DL-only", better: hybrid_residual,
     worse: dl, metric: DAC}
  - {claim: "Residual hybrid at 4 DL epochs (our check): improves scene compatibility (collision rate) over DL-only",
     better: hybrid_residual, worse: dl, metric: collision_rate}
  - {claim: "Residual hybrid at 4 DL epochs (our check): improves scene compatibility (overlap rate) over DL-only",
     better: hybrid_residual, worse: dl, metric: overlap_rate}
  - {claim: "Residual hybrid at 4 DL epochs (our check): beats the spline through the same DL key positions",
     better: hybrid_residual, worse: dl_spline, metric: minFDE}
  - {claim: "Residual hybrid at 4 DL epochs (our check): beats the spline through the same DL key positions on
       minADE", better: hybrid_residual, worse: dl_spline, metric: minADE}
  - {claim: "Residual hybrid at 4 DL epochs (our check): the learned correction beats the tracker it corrects",
     better: hybrid_residual, worse: dl_tracker, metric: minADE}
  - {claim: "DL ensemble at 4 epochs (our check): two seeds fused beat the first of them alone", better: dl_ensemble,
     worse: dl, metric: minFDE}
