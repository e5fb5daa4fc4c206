# Table 3 rows without the vehicle model: a holonomic point mass driven by velocity increments.
kinematics: false
max_speed_increment: 0.6  # m/s per step and axis
