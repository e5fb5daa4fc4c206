# SLURM sweeps through submitit: every Hydra job of a multirun becomes one task of a SLURM job array.
#   python -m hybrid.train -m ablation=main_table profile=paper trainer=gpu hydra/launcher=slurm \
#     hydra.launcher.partition=<your partition>
# It extends the plugin's own `submitit_slurm` schema (so every key is type-checked) and only sets what
# differs; a file named submitit_slurm.yaml would shadow that schema and include itself.
# Point MLFLOW_TRACKING_URI at a tracking server the compute nodes can reach (README, "Running at scale"):
# the sweep's parent run id reaches every task through the environment sbatch copies.
defaults:
  - submitit_slurm

partition: gpu
timeout_min: 240  # per task; a task that runs out is requeued and resumes (max_num_timeout below)
nodes: 1
tasks_per_node: 1  # one Hydra job per task; DDP inside a job is Lightning's (trainer.devices)
cpus_per_task: 8  # data loading workers + torch threads
gpus_per_node: 1
mem_gb: 32
array_parallelism: 16  # tasks of the array running at once
# a requeued task reruns its job: finished rows are skipped (same config hash), PPO continues from
# checkpoint.zip and Lightning from last.ckpt in the stage's work_dir, which must be on a shared filesystem
max_num_timeout: 3
signal_delay_s: 120
