# Kinematic single-track (bicycle) model; the action is (steering increment, speed increment).
kinematics: true
