# @package _global_
# The residual hybrid under Table 1's protocol with the DL stage trained four epochs (1500 optimiser steps instead of
# the default profile's 375): are the RL issue's hybrid targets met once the key positions are better? Beside it the
# same DL stage as member 0 of a two-seed ensemble. × seeds. Not a table of the paper.
# Run: python -m hybrid.train -m ablation=hybrid_dl_epochs4
defaults:
  - override /stage: hybrid
tracking:
  experiment: hybrid_dl_epochs4
  ablation: hybrid_dl_epochs4
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: hybrid_residual_epochs4,dl_ensemble_epochs4
      seed: 0,1,2
