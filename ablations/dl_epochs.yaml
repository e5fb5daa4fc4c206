# Not a table of the paper: the DL stage at four epochs (the default profile trains one), beside the heuristics and the
# spline through its own key positions, for issue 16's targets (DL-only minFDE ≤ 0.60 × lane-following's, DL keys +
# spline ≤ 0.55 ×, smooth on-road modes, informative probabilities) and the calibration's effect.
name: dl_epochs
title: "The DL stage trained four epochs (Table 1 protocol, the reference rows beside it)"
experiment: dl_epochs
report: dl_epochs
command: python -m hybrid.train -m ablation=dl_epochs
columns: [minADE, minFDE, MR, DAC, brier_minFDE, mode_entropy, collision_rate, overlap_rate, feasible_rate]
rows:
  - {key: cv, label: Constant velocity}
  - {key: lane_follow, label: Lane-following}
  - {key: dl, label: "DL only (decoder trajectories), 4 epochs"}
  - {key: dl_spline, label: "DL key positions + spline, 4 epochs"}
  - {key: dl_nocalib_spline, label: "DL key positions without calibration + spline, 4 epochs"}
claims:
  - {claim: "DL at 4 epochs (our check): the decoder beats lane-following", better: dl, worse: lane_follow,
     metric: minFDE}
  - {claim: "DL at 4 epochs (our check): its modes stay on the road as often as lane-following's", better: dl,
     worse: lane_follow, metric: DAC}
  - {claim: "DL at 4 epochs (our check): a spline through its key positions beats its decoder trajectories",
     better: dl_spline, worse: dl, metric: minFDE}
  - {claim: "DL at 4 epochs (our check): calibrating the key positions onto the drivable area helps the spline",
     better: dl_spline, worse: dl_nocalib_spline, metric: minFDE}
