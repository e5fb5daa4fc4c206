# Lightning on the CPU (the rest: TrainerConfig's defaults, hybrid/dl/config.py).
accelerator: cpu
