# Argoverse 1 forecasting CSVs. Point data.root at a folder of CSVs, or at one with train/ val/ test/.
# Map-free unless data.map_root names argoverse-api's map_files/ folder (the HD maps of MIA and PIT); the horizon
# (20 observed, 30 future steps at 10 Hz) is DataConfig's default.
name: av1
root: ???
