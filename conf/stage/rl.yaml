# Table 3 protocol: sub-scenes from ground-truth key positions; the spline through them and the
# kinematic tracker along them (hybrid/rl/tracker.py) are the reference rows.
name: rl
rows: [rl, spline, tracker]
