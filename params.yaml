# What `dvc repro` passes to every stage as Hydra overrides. `dvc exp run -S profile=smoke` switches scale.
profile: default
seeds: 0,1,2
# Table 3's four paper rows also run these seeds (ablation=rl_table_paper_rows): their claims get five seeds
paper_rl_seeds: 3,4
# every sweep runs `jobs` jobs at once (Hydra's joblib launcher), each with `threads` torch threads: on 2 cores
# three one-thread jobs finish a sweep sooner than one two-thread job at a time (a 3-seed sweep in one round)
jobs: 3
threads: 1
