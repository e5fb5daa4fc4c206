# @package _global_
# Table 2 row: model.attribute=type, model.stack=none (hybrid/dl/local_encoder.py).
row_name: type_attr
model:
  attribute: type
  stack: none
