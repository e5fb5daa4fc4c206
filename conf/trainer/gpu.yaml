# For GPU machines: `trainer=gpu trainer.devices=4 trainer.strategy=ddp`.
accelerator: gpu
devices: 1
strategy: auto
precision: bf16-mixed
