# Transformer PPO: Q = motion-state embedding, K/V = sub-scene context (hybrid/rl/policy.py; sizes: PolicyConfig).
name: transformer
# K/V: lanes (the paper's: the sub-scene's lane nodes) | lanes_agents (our variant: + the group's other agents)
context: lanes
