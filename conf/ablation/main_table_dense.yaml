# @package _global_
# Table 1 analogue on the dense-interaction preset (data=synthetic_dense), where scene compatibility is
# measurable. Run: python -m hybrid.train -m ablation=main_table_dense
defaults:
  - override /stage: hybrid
  - override /data: synthetic_dense
tracking:
  experiment: main_table_dense
  ablation: main_table_dense
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: main,hybrid_residual  # every row with the paper's settings; the hybrid on the residual policy
      seed: 0,1,2
