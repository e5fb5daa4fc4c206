accelerator: cpu
devices: 1
strategy: auto
precision: 32-true
# every scene featurised once before the first epoch (identical batches); a split beyond the budget is not
cache_graphs: true
graph_cache_mib: 2048
