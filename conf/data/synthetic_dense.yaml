# The dense-interaction preset of the embedded generator (`data=synthetic_dense`): junction maps only
# (intersections with unprotected turns, T-junctions, merges), three times the traffic a map's lanes
# support, and drivers who follow at 0.4 x the default headway and minimum gap (queues, tight merges).
# profile=default, seed 0: constant velocity val_collision_rate 0.0046 (default data 0.0025), val_overlap_rate
# 0.109 (default data 0.143); README "Metrics".
defaults:
  - synthetic
  - _self_
synthetic:
  families: {straight: 0.0, curved: 0.0, intersection: 2.0, t_junction: 1.5, merge: 1.5}
  min_agents: 10
  max_agents: 16
  density: 3.0
  gap_scale: 0.4
