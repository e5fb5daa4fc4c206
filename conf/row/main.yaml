# @package _global_
# The main table's job with the paper's settings: every row of the hybrid stage (conf/stage/hybrid.yaml), the
# paper's hybrid among them. ablation=main_table sweeps it beside row=hybrid_residual.
defaults:
  - override /stage: hybrid
