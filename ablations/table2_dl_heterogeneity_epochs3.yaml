# Table 2's protocol with the DL stage trained three epochs instead of one (the DL issue: at one epoch the four
# encodings cannot differ). Not a table of the paper; the paper's numbers are Table 2's, at 64 epochs on AV1.
name: dl_table_epochs3
title: "Table 2 at three epochs: heterogeneity encodings in the DL stage"
experiment: dl_table_epochs3
report: table2_dl_heterogeneity_epochs3
command: python -m hybrid.train -m ablation=dl_table_epochs3
columns: [minADE, minFDE, MR, DAC, brier_minFDE, mode_entropy]
rows:
  - {key: none, label: "attr / · stack /, 3 epochs"}
  - {key: type_attr, label: "attr Lane/Agent · stack /, 3 epochs"}
  - {key: dir_attr_type_stack, label: "attr L/R/F/B · stack Lane/Agent, 3 epochs"}
  - {key: type_attr_dir_stack, label: "attr Lane/Agent · stack L/R/F/B (paper's), 3 epochs"}
# Table 2's claims, pair by pair, at the stronger budget
claims:
  - {claim: "DL at 3 epochs: lane/agent attributes beat no heterogeneity", better: type_attr, worse: none,
     metric: minFDE}
  - {claim: "DL at 3 epochs: direction attributes with type stacking beat lane/agent attributes",
     better: dir_attr_type_stack, worse: type_attr, metric: minFDE}
  - {claim: "DL at 3 epochs: type attributes with direction stacking (the paper's) beat direction attributes with
       type stacking", better: type_attr_dir_stack, worse: dir_attr_type_stack, metric: minFDE}
