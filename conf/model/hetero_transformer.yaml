# The heterogeneous graph Transformer of the DL stage (hybrid/dl). Table 2 sweeps the heterogeneity, two groupings of
# the local graph's sources (hybrid/dl/local_encoder.py: type, dir or none): the attribute appended to each source and
# the classes the attention blocks are stacked per; conf/row/ names the four combinations of Table 2.
attribute: type
stack: dir
dim: 64
num_modes: 6
key_steps: [10, 20, 30]  # also the RL stage's goals (rl.key_steps, conf/config.yaml)
num_observed: ${data.num_observed}
num_future: ${data.num_future}
