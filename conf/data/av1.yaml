# Argoverse 1 forecasting CSVs. Point data.root at a folder of CSVs, or at one with train/ val/ test/.
# Map-free unless data.map_root names argoverse-api's map_files/ folder (the HD maps of MIA and PIT).
name: av1
root: ???
map_root: null
map_radius: 50.0
num_observed: 20
num_future: 30
dt: 0.1
