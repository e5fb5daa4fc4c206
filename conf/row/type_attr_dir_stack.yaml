# @package _global_
# Table 2 row: model.attribute=type, model.stack=dir (hybrid/dl/local_encoder.py).
row_name: type_attr_dir_stack
model:
  attribute: type
  stack: dir
