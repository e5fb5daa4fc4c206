# Vanilla PPO: an MLP over the flattened padded observation; its first layer embeds each observation
# group (motion, lanes, agents) separately, `dim` units each (hybrid/rl/policy.py, KeyWiseMLP).
name: mlp
# input groups: lanes (motion + lanes, as the paper's context) | lanes_agents (+ the group's other agents)
context: lanes
