name: baseline
rows: [cv, lane_follow]
