# Argoverse conventions: a miss is an FDE above 2 m (also the DL stage's val_MR, conf/config.yaml).
miss_threshold: 2.0
# DAC as the leaderboard scores it: the focal agent, every mode (logged as val_DAC); the all-agent DAC is
# logged beside it as val_DAC_all either way. `all` makes val_DAC the all-agent one.
dac_agents: focal
