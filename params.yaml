# What `dvc repro` passes to every stage as Hydra overrides. `dvc exp run -S profile=smoke` switches scale.
profile: default
seeds: 0,1,2
