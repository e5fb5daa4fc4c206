# Table 3 rows without the vehicle model: a holonomic point mass driven by velocity increments.
kinematics: false
