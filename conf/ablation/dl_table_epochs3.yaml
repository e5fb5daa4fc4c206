# @package _global_
# Table 2 with the DL stage trained three epochs (trainer.max_epochs=3: 1125 optimiser steps at profile=default, where
# Table 2 trains one, 375): the four heterogeneity encodings × seeds, with room to differ. A budget for the default
# profile, not a table of the paper (at profile=paper, Table 2 itself trains the paper's 64 epochs).
# Run: python -m hybrid.train -m ablation=dl_table_epochs3
defaults:
  - override /stage: dl
tracking:
  experiment: dl_table_epochs3
  ablation: dl_table_epochs3
trainer:
  max_epochs: 3
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: none,type_attr,dir_attr_type_stack,type_attr_dir_stack
      seed: 0,1,2
