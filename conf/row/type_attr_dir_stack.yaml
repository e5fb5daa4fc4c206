# @package _global_
# Table 2 row: model.heterogeneity=type_attr_dir_stack.
row_name: type_attr_dir_stack
model:
  heterogeneity: type_attr_dir_stack
