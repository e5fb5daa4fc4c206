uri: null
experiment: hybrid
rerun_scenes: 8
