# @package _global_
# Table 1 row, our variant (README "Deviations": the residual action): the paper's hybrid with the policy of Table 3's
# transformer_kin_residual (the same policy, env and reward config; Table 3 evaluates no checkpoints of it, so
# the two train their own policy, to different weights) driving along the calibrated DL key positions. Only the
# hybrid row runs: the job's other rows would repeat the main job's.
defaults:
  - override /stage: hybrid
stage:
  rows: [hybrid]
policy:
  action: residual
reward:
  goal_form: spline
  goal_sigma: 0.5
