# For GPU machines: `trainer=gpu trainer.devices=4 trainer.strategy=ddp`.
accelerator: gpu
devices: 1
strategy: auto
precision: bf16-mixed
# every scene featurised once before the first epoch (identical batches); a split beyond the budget is not
cache_graphs: true
graph_cache_mib: 2048
