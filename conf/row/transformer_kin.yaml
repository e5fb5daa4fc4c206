# @package _global_
# Table 3 row: policy=transformer, env=kinematic.
defaults:
  - override /policy: transformer
  - override /env: kinematic
row_name: transformer_kin
