# Transformer PPO: Q = motion-state embedding, K/V = sub-scene context (hybrid/rl/policy.py).
name: transformer
dim: 64
num_heads: 4
num_encoder_layers: 2
num_decoder_layers: 2
# K/V: lanes (the paper's: the sub-scene's lane nodes) | lanes_agents (our variant: + the group's other agents)
context: lanes
