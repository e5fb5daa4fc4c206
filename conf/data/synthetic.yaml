# The embedded default: generated maps and traffic (hybrid/data/synthetic, knobs in data.synthetic). Counts are set
# by the profile, the horizon is DataConfig's default.
name: synthetic
