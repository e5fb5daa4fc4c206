"""Lightning's MLflow logger, pointed at a row run of ours (never at the refused file store)."""

from __future__ import annotations

from lightning.pytorch.loggers import MLFlowLogger

from hybrid.tracking.runs import Run, Tracker


def mlflow_logger(tracker: Tracker, run: Run) -> MLFlowLogger:
    """Per-epoch DL losses and metrics land in `run`; best checkpoints are logged as its artifacts."""
    return MLFlowLogger(tracking_uri=tracker.uri, run_id=run.run_id, log_model=False)
