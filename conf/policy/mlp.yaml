# Vanilla PPO: an MLP over the flattened padded observation.
name: mlp
