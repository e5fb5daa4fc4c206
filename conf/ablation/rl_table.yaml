# @package _global_
# Table 3: {vanilla, Transformer} PPO × {point mass, kinematics} × seeds. Run: python -m hybrid.train -m ablation=rl_table
defaults:
  - override /stage: rl
tracking:
  experiment: rl_table
  ablation: rl_table
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: vanilla,vanilla_kin,transformer,transformer_kin,transformer_kin_agents,vanilla_kin_residual,transformer_kin_residual
      seed: 0,1,2
