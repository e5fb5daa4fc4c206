"""MLflow runs and rerun recordings: the only code that knows about either."""
