# Table 3 of the paper: vanilla vs Transformer PPO, with and without the kinematic model (val sub-scenes from
# ground-truth key positions). `spline` and `tracker` are our non-learned references through the same key positions:
# a cubic spline, and pure pursuit + speed control on the env's own bicycle model and bounds.
name: rl_table
title: "Table 3: the RL stage (sub-scenes from ground-truth key positions; untrained_minADE on the first rl.untrained_eval_scenes val scenes)"
experiment: rl_table
report: table3_rl
command: python -m hybrid.train -m ablation=rl_table
# the dataset and split of the paper's numbers: a Δ is computed only for runs on the same data
paper_source: {data: av1, split: val, label: AV1 val}
# untrained_minADE: the same rollouts with the policy's initial weights (training must beat it), on the first
# rl.untrained_eval_scenes val scenes (1000 in this table at profile=default, conf/ablation/rl_table.yaml): compare it with minADE through the paired claims
# of claims.md, which score both on those scenes, not with the minADE column (all val scenes)
columns: [minADE, minFDE, untrained_minADE, MR, DAC, DAC_all, collision_rate, overlap_rate, feasible_rate, goal_reach_rate]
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
  - {key: vanilla_kin_dagger, label: "Vanilla policy + kinematics, trained by DAgger on the tracker instead of PPO (our variant)"}
  - {key: transformer_kin_dagger, label: "Transformer policy + kinematics, trained by DAgger on the tracker instead of PPO (our variant)"}
  - {key: spline, label: Cubic spline through the key positions (reference)}
  - {key: tracker, label: Kinematic tracker along the key positions (reference)}
# The claims this table tests (hybrid/report.py): `better` beats `worse` on `metric` (per-scene, paired over
# seeds and scenes; `better_split`/`worse_split` pick another per-scene table of the same run, e.g. the
# untrained policy's). A claim is listed only when the spec has both rows. kind steps_to_target: agent-steps to a
# common checkpoint val minADE (`checkpoint_val_minADE`).
claims:
  - {claim: "RL: Transformer PPO beats vanilla PPO (point mass)", better: transformer, worse: vanilla, metric: minADE}
  - {claim: "RL: Transformer PPO beats vanilla PPO (kinematics)", better: transformer_kin, worse: vanilla_kin,
     metric: minADE}
  - {claim: "RL: the kinematic model improves accuracy (vanilla PPO)", better: vanilla_kin, worse: vanilla,
     metric: minADE}
  - {claim: "RL: the kinematic model improves accuracy (Transformer PPO)", better: transformer_kin,
     worse: transformer, metric: minADE}
  - {claim: "RL: the kinematic model speeds up training (vanilla PPO)", kind: steps_to_target, better: vanilla_kin,
     worse: vanilla, metric: checkpoint_val_minADE}
  - {claim: "RL: the kinematic model speeds up training (Transformer PPO)", kind: steps_to_target,
     better: transformer_kin, worse: transformer, metric: checkpoint_val_minADE}
  - {claim: "RL: trained on a small fraction of the training set, the policy generalises to val (vs the spline)",
     better: transformer_kin, worse: spline, metric: minADE}
  - {claim: "RL: trained on a small fraction of the training set, the policy generalises to val (vs the non-learned
       tracker on the bicycle model)", better: transformer_kin, worse: tracker, metric: minADE}
  - {claim: "RL (our check): vanilla PPO beats its own untrained initialisation", better: vanilla, worse: vanilla,
     worse_split: val_untrained, metric: minADE}
  - {claim: "RL (our check): vanilla PPO + kinematics beats its own untrained initialisation", better: vanilla_kin,
     worse: vanilla_kin, worse_split: val_untrained, metric: minADE}
  - {claim: "RL (our check): Transformer PPO beats its own untrained initialisation", better: transformer,
     worse: transformer, worse_split: val_untrained, metric: minADE}
  - {claim: "RL (our check): Transformer PPO + kinematics beats its own untrained initialisation",
     better: transformer_kin, worse: transformer_kin, worse_split: val_untrained, metric: minADE}
  # the same policies, observations and direct action, trained by imitation of the tracker (DAgger) instead of PPO
  - {claim: "RL (our check): trained by DAgger on the tracker instead of by PPO, the paper's Transformer policy +
       kinematics is more accurate", better: transformer_kin_dagger, worse: transformer_kin, metric: minADE}
  - {claim: "RL (our check): trained by DAgger on the tracker instead of by PPO, the vanilla policy + kinematics is
       more accurate", better: vanilla_kin_dagger, worse: vanilla_kin, metric: minADE}
  - {claim: "RL (our check): trained by DAgger, the Transformer policy beats the vanilla one (kinematics)",
     better: transformer_kin_dagger, worse: vanilla_kin_dagger, metric: minADE}
  - {claim: "RL (our check): trained by DAgger, the Transformer policy + kinematics beats the tracker it imitates",
     better: transformer_kin_dagger, worse: tracker, metric: minADE}
