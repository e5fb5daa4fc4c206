# `python -m hybrid.predict`: the leaderboard file of the test split (AV1: argoverse-api's h5, AV2: av2's parquet).
output: null  # required by hybrid.predict: a .h5 path for data=av1, a .parquet path for data=av2
run_id: null  # an MLflow run id whose trained stage predicts; null: the stage found by this config's hash
