accelerator: cpu
devices: 1
strategy: auto
precision: 32-true
