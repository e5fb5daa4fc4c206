# @package _global_
# Table 2 row: model.heterogeneity=dir_attr_type_stack.
row_name: dir_attr_type_stack
model:
  heterogeneity: dir_attr_type_stack
