# Transformer PPO: Q = motion-state embedding, K/V = sub-scene context (hybrid/rl/policy.py).
name: transformer
dim: 64
num_heads: 4
num_encoder_layers: 2
num_decoder_layers: 2
# the layers run through hybrid/rl/policy.py's functional forward (same math, less Python); false: nn.Transformer*
lean_forward: true
