# @package _global_
# Table 1 analogue: every predictor on the same val split, × seeds. Run: python -m hybrid.train -m ablation=main_table
defaults:
  - override /stage: hybrid
tracking:
  experiment: main_table
  ablation: main_table
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: main,hybrid_residual  # every row with the paper's settings; the hybrid on the residual policy
      seed: 0,1,2
