# @package _global_
# Table 3 row: policy=mlp, env=point_mass.
defaults:
  - override /policy: mlp
  - override /env: point_mass
row_name: vanilla
