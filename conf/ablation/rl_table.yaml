# @package _global_
# Table 3: {vanilla, Transformer} PPO × {point mass, kinematics} × seeds. Run: python -m hybrid.train -m ablation=rl_table
defaults:
  - override /stage: rl
rl:
  # Table 3's claims score these on the val scenes every row is scored on (1000 at profile=default), not on the
  # profile's subsets (250 untrained, 50 per checkpoint): the untrained check pairs the initial weights with the
  # trained policy scene by scene, and the checkpoints are all "kinematics speeds up training" rests on. A
  # 1000-scene checkpoint evaluation costs about as much as the Transformer's whole training, so there are four
  # (every 20000 agent-steps, not the profile's eight), and the variant rows, which no such claim reads, turn
  # them off (conf/row/). The subset's size leaves training unchanged; where the checkpoints fall does not
  # (a policy evaluated at other steps trains to other weights: README, "Outputs")
  untrained_eval_scenes: 1000
  checkpoint_eval_scenes: 1000
  checkpoint_eval_every: 20000
tracking:
  experiment: rl_table
  ablation: rl_table
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      row: vanilla,vanilla_kin,transformer,transformer_kin,transformer_kin_agents,vanilla_kin_residual,transformer_kin_residual,vanilla_kin_dagger,transformer_kin_dagger
      seed: 0,1,2
