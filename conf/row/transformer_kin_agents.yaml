# @package _global_
# Table 3 row, our variant: policy=transformer with the other agents in its K/V (policy.context=lanes_agents), env=kinematic.
defaults:
  - override /policy: transformer
  - override /env: kinematic
row_name: transformer_kin_agents
policy:
  context: lanes_agents
rl:
  checkpoint_eval_every: 0  # no claim reads a variant's checkpoints (conf/ablation/rl_table.yaml)
