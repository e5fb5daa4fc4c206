# The heterogeneous graph Transformer of the DL stage (hybrid/dl). Table 2 sweeps `heterogeneity`.
heterogeneity: type_attr_dir_stack
dim: 64
num_modes: 6
local_radius: 50.0
key_steps: [10, 20, 30]
num_observed: ${data.num_observed}
num_future: ${data.num_future}
