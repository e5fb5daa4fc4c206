# Not a table of the paper: the width σ of the goal reward's heat map (reward.goal_sigma) under Table 3's protocol
# (val sub-scenes from ground-truth key positions, the paper's direct action, the linear time-aware path). The paper
# builds the heat map "based on the Standard Normal distribution centered at the target position" without a unit;
# σ = 1 m reads it in metres, σ = 2 m is our choice (RewardConfig's default, Table 3's rows), 0.5 m is narrower.
name: goal_width
title: "The goal heat map's width σ (Table 3 protocol: ground-truth key positions, the paper's direct action)"
experiment: goal_width
report: goal_width
command: python -m hybrid.train -m ablation=goal_width
columns: [minADE, minFDE, untrained_minADE, MR, DAC, collision_rate, feasible_rate, goal_reach_rate]
rows:
  - {key: transformer_kin, label: "Transformer-PPO + kinematics, σ = 2 m (ours; Table 3's row)"}
  - {key: transformer_kin_sigma1, label: "Transformer-PPO + kinematics, σ = 1 m (the paper's standard normal in metres)"}
  - {key: transformer_kin_sigma05, label: "Transformer-PPO + kinematics, σ = 0.5 m"}
  - {key: vanilla_kin, label: "Vanilla-PPO + kinematics, σ = 2 m (ours; Table 3's row)"}
  - {key: vanilla_kin_sigma1, label: "Vanilla-PPO + kinematics, σ = 1 m (the paper's standard normal in metres)"}
  - {key: spline, label: Cubic spline through the key positions (reference)}
  - {key: tracker, label: Kinematic tracker along the key positions (reference)}
claims:
  - {claim: "Goal width (our check): σ = 1 m, the paper's standard normal, beats our σ = 2 m (Transformer PPO +
       kinematics)", better: transformer_kin_sigma1, worse: transformer_kin, metric: minADE}
  - {claim: "Goal width (our check): σ = 1 m beats our σ = 2 m (vanilla PPO + kinematics)",
     better: vanilla_kin_sigma1, worse: vanilla_kin, metric: minADE}
  - {claim: "Goal width (our check): σ = 0.5 m beats σ = 1 m (Transformer PPO + kinematics)",
     better: transformer_kin_sigma05, worse: transformer_kin_sigma1, metric: minADE}
  - {claim: "Goal width (our check): Transformer PPO beats vanilla PPO at σ = 1 m (kinematics)",
     better: transformer_kin_sigma1, worse: vanilla_kin_sigma1, metric: minADE}
  - {claim: "Goal width (our check): at σ = 0.5 m, Transformer PPO + kinematics beats the non-learned tracker",
     better: transformer_kin_sigma05, worse: tracker, metric: minADE}
