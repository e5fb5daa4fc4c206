# The embedded default: generated maps and traffic (hybrid/data/synthetic). Counts are set by the profile.
name: synthetic
root: null
num_observed: 20
num_future: 30
dt: 0.1
