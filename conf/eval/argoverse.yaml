# Argoverse conventions: a miss is an FDE above 2 m.
miss_threshold: 2.0
collision_distance: 1.0
