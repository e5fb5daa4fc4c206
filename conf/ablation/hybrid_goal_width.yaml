# @package _global_
# The hybrid under Table 1's protocol (calibrated DL key positions) on the goal-width table's σ = 0.5 m policy, beside
# the DL rows it refines, × seeds. Not a table of the paper. Run: python -m hybrid.train -m ablation=hybrid_goal_width
defaults:
  - override /stage: hybrid
tracking:
  experiment: hybrid_goal_width
  ablation: hybrid_goal_width
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: main_sigma05
      seed: 0,1,2
