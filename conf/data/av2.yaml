# Argoverse 2 motion forecasting scenarios with their HD maps (read through the official av2 API).
name: av2
root: ???
num_observed: 50
num_future: 60
dt: 0.1
