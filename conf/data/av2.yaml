# Argoverse 2 motion forecasting scenarios with their HD maps (read through the official av2 API), at 10 Hz.
name: av2
root: ???
num_observed: 50
num_future: 60
