# @package _global_
# The DL stage trained four epochs instead of the default profile's one (1500 optimiser steps instead of 375), beside
# the heuristics it must beat, × seeds. Not a table of the paper. Run: python -m hybrid.train -m ablation=dl_epochs
defaults:
  - override /stage: hybrid
tracking:
  experiment: dl_epochs
  ablation: dl_epochs
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: dl_epochs4
      seed: 0,1,2
