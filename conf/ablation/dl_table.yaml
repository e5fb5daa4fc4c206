# @package _global_
# Table 2: the four heterogeneity encodings × seeds. Run: python -m hybrid.train -m ablation=dl_table
defaults:
  - override /stage: dl
tracking:
  experiment: dl_table
  ablation: dl_table
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: none,type_attr,dir_attr_type_stack,type_attr_dir_stack
      seed: 0,1,2
