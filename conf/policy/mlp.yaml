# Vanilla PPO: an MLP over the flattened padded observation; its first layer embeds each observation
# group (motion, lanes, agents) separately, `dim` units each (hybrid/rl/policy.py, KeyWiseMLP).
name: mlp
dim: 64
