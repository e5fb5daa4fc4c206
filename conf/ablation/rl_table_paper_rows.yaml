# @package _global_
# Table 3's four paper rows on two more seeds (the study's seeds 3 and 4): the claims between them (Transformer
# vs vanilla, kinematics) rest on the seeds both rows share, so these get five where the variants get three.
# Run after ablation=rl_table: python -m hybrid.train -m ablation=rl_table_paper_rows
defaults:
  - rl_table
hydra:
  sweeper:
    params:
      row: vanilla,vanilla_kin,transformer,transformer_kin
      seed: 3,4
