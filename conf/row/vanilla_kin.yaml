# @package _global_
# Table 3 row: policy=mlp, env=kinematic.
defaults:
  - override /policy: mlp
  - override /env: kinematic
row_name: vanilla_kin
