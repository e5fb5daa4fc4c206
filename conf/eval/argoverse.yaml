# Argoverse conventions: a miss is an FDE above 2 m.
miss_threshold: 2.0
collision_distance: 1.0
# DAC as the leaderboard scores it: the focal agent, every mode (logged as val_DAC); the all-agent DAC is
# logged beside it as val_DAC_all either way. `all` makes val_DAC the all-agent one.
dac_agents: focal
