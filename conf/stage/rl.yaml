# Table 3 protocol: sub-scenes from ground-truth key positions; the spline through them is the reference row.
name: rl
rows: [rl, spline]
