# @package _global_
# Table 2 row: model.heterogeneity=none.
row_name: none
model:
  heterogeneity: none
