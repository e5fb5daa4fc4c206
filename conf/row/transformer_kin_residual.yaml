# @package _global_
# Table 3 row, our variant (README "Deviations": the residual action): policy=transformer, env=kinematic; the policy
# outputs a bounded correction to the tracker's action (policy.action=residual) along the spline time-aware path
# (reward.goal_form=spline), scored with a narrow goal heat map (reward.goal_sigma=0.5 m).
defaults:
  - override /policy: transformer
  - override /env: kinematic
row_name: transformer_kin_residual
policy:
  action: residual
reward:
  goal_form: spline
  goal_sigma: 0.5
rl:
  checkpoint_eval_every: 0  # no claim reads a variant's checkpoints (conf/ablation/rl_table.yaml)
