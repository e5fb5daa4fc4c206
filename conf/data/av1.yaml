# Argoverse 1 forecasting CSVs (map-free here). Point data.root at a folder of CSVs, or at one with train/ val/ test/.
name: av1
root: ???
num_observed: 20
num_future: 30
dt: 0.1
