# The root of the config tree. Groups mirror the package: data/ ↔ hybrid/data, model/ and trainer/ ↔ hybrid/dl,
# policy/ env/ reward/ rl/ tracker/ ↔ hybrid/rl, eval/ ↔ hybrid/eval, tracking/ ↔ hybrid/tracking, predict/ ↔ hybrid/predict.py.
defaults:
  - base_config
  - data: synthetic
  - model: hetero_transformer
  - trainer: cpu
  - policy: transformer
  - env: kinematic
  - reward: paper
  - rl: ppo
  - tracker: pure_pursuit
  - eval: argoverse
  - stage: hybrid
  - tracking: mlflow
  - predict: leaderboard
  - profile: default
  - ablation: null
  - row: null  # after the table: a row's own setting wins over its table's (conf/row/transformer_kin_agents.yaml)
  - override hydra/job_logging: default
  - _self_

# settings two stages share, each set once in its own group and referenced here (hybrid.config.Config checks them)
trainer:
  miss_threshold: ${eval.miss_threshold}  # the DL stage's val_MR is the evaluation's MR (conf/eval/)
rl:
  key_steps: ${model.key_steps}  # the RL stage drives to the key positions the DL stage predicts (conf/model/)

seed: 0
# torch intra-op threads of the whole process (DL and RL), set once by each entry point (hybrid/runtime.py)
num_threads: 2

hydra:
  job:
    chdir: false
  run:  # the pid keeps commands started in the same second apart
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}-${pid:}
    subdir: ${hydra.job.num}
  callbacks:
    mlflow_sweep:
      _target_: hybrid.tracking.callbacks.MlflowSweepCallback
