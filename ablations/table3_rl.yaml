# Table 3 of the paper: vanilla vs Transformer PPO, with and without the kinematic model (val sub-scenes from
# ground-truth key positions). `spline` and `tracker` are our non-learned references through the same key positions:
# a cubic spline, and pure pursuit + speed control on the env's own bicycle model and bounds.
name: rl_table
title: "Table 3: the RL stage (sub-scenes from ground-truth key positions)"
experiment: rl_table
report: table3_rl
command: python -m hybrid.train -m ablation=rl_table
# untrained_minADE: the same rollouts with the policy's initial weights (training must beat it)
columns: [minADE, minFDE, untrained_minADE, MR, DAC, collision_rate, feasible_rate, goal_reach_rate]
rows:
  - key: vanilla
    label: Vanilla-PPO
    paper: {minADE: 0.32, minFDE: 0.63}
  - key: vanilla_kin
    label: Vanilla-PPO + kinematics
    paper: {minADE: 0.23, minFDE: 0.50}
  - key: transformer
    label: Transformer-PPO
    paper: {minADE: 0.29, minFDE: 0.53}
  - key: transformer_kin
    label: Transformer-PPO + kinematics (paper's)
    paper: {minADE: 0.19, minFDE: 0.43}
  - {key: transformer_kin_agents, label: "Transformer-PPO + kinematics, K/V = lanes + agents (our variant)"}
  - {key: vanilla_kin_residual, label: "Vanilla-PPO + kinematics, residual on the tracker, spline path (our variant)"}
  - {key: transformer_kin_residual, label: "Transformer-PPO + kinematics, residual on the tracker, spline path (our variant)"}
  - {key: spline, label: Cubic spline through the key positions (reference)}
  - {key: tracker, label: Kinematic tracker along the key positions (reference)}
