# @package _global_
# Table 2 row: model.heterogeneity=type_attr.
row_name: type_attr
model:
  heterogeneity: type_attr
