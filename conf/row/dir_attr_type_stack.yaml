# @package _global_
# Table 2 row: model.attribute=dir, model.stack=type (hybrid/dl/local_encoder.py).
row_name: dir_attr_type_stack
model:
  attribute: dir
  stack: type
