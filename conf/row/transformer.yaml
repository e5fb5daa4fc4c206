# @package _global_
# Table 3 row: policy=transformer, env=point_mass.
defaults:
  - override /policy: transformer
  - override /env: point_mass
row_name: transformer
