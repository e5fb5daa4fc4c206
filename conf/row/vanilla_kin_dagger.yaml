# @package _global_
# Table 3 row, our variant (README "Deviations": DAgger): vanilla PPO's MLP policy, observation and direct action
# (policy=mlp, env=kinematic), trained by imitation of the kinematic tracker (DAgger, the settings of
# hybrid.rl.imitation.ImitationConfig) instead of by PPO; the same training sub-scenes and slots as PPO's.
defaults:
  - override /policy: mlp
  - override /env: kinematic
row_name: vanilla_kin_dagger
stage:
  rows: [vanilla_kin_dagger, spline, tracker]
rl:
  checkpoint_eval_every: 0  # no PPO training: nothing to checkpoint
