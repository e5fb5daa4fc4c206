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
  - row: null
  - ablation: null
  - override hydra/job_logging: default
  - _self_

seed: 0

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
