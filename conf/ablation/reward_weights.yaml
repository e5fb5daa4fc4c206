# @package _global_
# The reward weights (w1, w2, w3: the presets conf/reward/{accuracy,paper,safety}.yaml, each a
# reward.weights.{goal,smooth,collision}) around the paper's 0.6/0.1/0.5, crossed with the own-vs-mean mix α.
# Run: python -m hybrid.train -m ablation=reward_weights
defaults:
  - override /stage: rl
tracking:
  experiment: reward_weights
  ablation: reward_weights
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: accuracy,paper,safety
      reward.alpha: 0.5,0.6,0.8,1.0
