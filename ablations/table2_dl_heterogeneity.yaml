# Table 2 of the paper: ways of encoding the heterogeneous local context (Argoverse 1 val).
name: dl_table
title: "Table 2: heterogeneity encodings in the DL stage"
experiment: dl_table
report: table2_dl_heterogeneity
command: python -m hybrid.train -m ablation=dl_table
paper_source: {data: av1, split: val, label: AV1 val}
columns: [minADE, minFDE, MR, DAC]
rows:
  - key: none
    label: "attr / · stack /"
    paper: {minADE: 0.735, minFDE: 1.160, MR: 0.124}
  - key: type_attr
    label: "attr Lane/Agent · stack /"
    paper: {minADE: 0.727, minFDE: 1.149, MR: 0.122}
  - key: dir_attr_type_stack
    label: "attr L/R/F/B · stack Lane/Agent"
    paper: {minADE: 0.712, minFDE: 1.138, MR: 0.121}
  - key: type_attr_dir_stack
    label: "attr Lane/Agent · stack L/R/F/B (paper's)"
    paper: {minADE: 0.709, minFDE: 1.114, MR: 0.117}
# the paper's ordering none > type_attr > dir_attr_type_stack > type_attr_dir_stack (minFDE), pair by pair
claims:
  - {claim: "DL: lane/agent attributes beat no heterogeneity", better: type_attr, worse: none, metric: minFDE}
  - {claim: "DL: direction attributes with type stacking beat lane/agent attributes", better: dir_attr_type_stack,
     worse: type_attr, metric: minFDE}
  - {claim: "DL: type attributes with direction stacking (the paper's) beat direction attributes with type
       stacking", better: type_attr_dir_stack, worse: dir_attr_type_stack, metric: minFDE}
