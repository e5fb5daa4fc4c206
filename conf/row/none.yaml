# @package _global_
# Table 2 row: model.attribute=none, model.stack=none (hybrid/dl/local_encoder.py).
row_name: none
model:
  attribute: none
  stack: none
