# The paper's whole method, with every reference predictor on the same val split (Table 1 analogue).
name: hybrid
rows: [cv, lane_follow, dl, dl_spline, dl_tracker, hybrid]
