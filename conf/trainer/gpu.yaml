# For GPU machines: `trainer=gpu trainer.devices=4 trainer.strategy=ddp`.
accelerator: gpu
precision: bf16-mixed
