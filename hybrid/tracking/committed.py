"""Reuse of the committed study (`results/`): a table row whose key matches a committed run is copied into the
store instead of being computed again, so that a fresh clone's `dvc repro` computes only the rows that changed.

A row's key (`config_hash`, or a reference row's `reference_hash`, both set by `hybrid.stages`) covers its
config, the source of every module the row runs and the data's manifest: a committed run with the same key is the
run the row would make, up to floating-point noise. The copy is a finished child run of the job with
the committed run's final metrics, the curves and per-scene tables a report reads and (for the run the report
takes it from) the Figure-4 panel; its `committed.*` tags name the run, commit and times that computed it, and a
report cites those. Rerun recordings and stage outputs are not in `results/`, so a copy has neither.
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path
from typing import Any

import pandas as pd
from mlflow.entities import Metric, RunStatus
from mlflow.utils.mlflow_tags import MLFLOW_PARENT_RUN_ID

from hybrid.tracking.results import (
    HASH_COLUMNS,
    PANEL_ARTIFACT,
    PANEL_ROW,
    PANEL_TABLE,
    PER_SCENE_DIR,
    Results,
    committed_tags,
    read_results,
)
from hybrid.tracking.runs import Tracker, run_name

log = logging.getLogger(__name__)
BATCH = 1000  # MLflow's limit of metrics per log_batch call


class ReusingTracker(Tracker):
    """A `Tracker` whose `finished_row` also finds the committed runs of `table` in `results_dir`.

    :param table: the table (ablation) whose committed runs may stand in for this job's rows
    :param results_dir: the committed results (`python -m hybrid.report` writes them)
    """

    def __init__(self, *args: Any, table: str, results_dir: Path, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.table = table
        self.results_dir = results_dir
        self._committed: Results | None = None

    def finished_row(
        self, row: str, hash_tag: str, value: str, this_parent_only: bool = False
    ) -> dict[str, float] | None:
        finished = super().finished_row(row, hash_tag, value, this_parent_only)
        if finished is not None or this_parent_only or not value:  # an empty key is a run without one
            return finished
        committed = self._committed_results()
        runs = committed.runs
        match = runs[(runs["table"] == self.table) & (runs["row"] == row) & (runs[hash_tag] == value)]
        if not len(match):
            return None
        entry = match.sort_values("start_time").iloc[-1]
        log.info("row %s: the committed run %s has the same key; copied from %s", row, entry.run_id, self.results_dir)
        return self._copy(committed, entry)

    def _committed_results(self) -> Results:
        if self._committed is None:
            self._committed = read_results(self.results_dir) or Results.empty()
        return self._committed

    def _copy(self, committed: Results, entry: pd.Series) -> dict[str, float]:
        """A finished child run holding what `results/` has of the committed run `entry`; its final metrics."""
        tags = {
            MLFLOW_PARENT_RUN_ID: self.parent.run_id,
            "row": entry.row,
            "seed": entry.seed,
            "ablation": self.table,
            "profile": entry.profile,
            "data": entry.data,
            "git_commit": entry.git_commit,
            **{column: entry[column] for column in HASH_COLUMNS if entry[column]},
            **committed_tags(entry),
        }
        copy = self.client.create_run(self.experiment_id, run_name=run_name(entry.row, int(entry.seed)), tags=tags)
        copy_id = copy.info.run_id
        try:
            metrics = self._log_committed(copy_id, committed, entry)
        except BaseException:  # a copy cut short is not a finished row: mark it so, as `Tracker.row_run` does
            self.client.set_terminated(copy_id, RunStatus.to_string(RunStatus.FAILED))
            raise
        self.client.set_terminated(copy_id, RunStatus.to_string(RunStatus.FINISHED))
        return metrics

    def _log_committed(self, copy_id: str, committed: Results, entry: pd.Series) -> dict[str, float]:
        """Log to the run `copy_id` the final metrics, curves, per-scene tables and panel of `entry`; its final
        metrics."""
        run_id = entry.run_id
        finals = committed.metrics[committed.metrics["run_id"] == run_id]
        histories = committed.histories[committed.histories["run_id"] == run_id]
        now = int(time.time() * 1000)
        # a curve's final value is its last step, which MLflow reports as the metric's value
        curves = set(histories["key"])
        final = zip(finals.key, finals.value, strict=True)
        metrics = [Metric(k, float(v), now, 0) for k, v in final if k not in curves]
        steps = zip(histories.key, histories.step, histories.value, strict=True)
        metrics += [Metric(k, float(v), now, int(s)) for k, s, v in steps]
        for start in range(0, len(metrics), BATCH):
            self.client.log_batch(copy_id, metrics=metrics[start : start + BATCH])
        scenes = committed.per_scene[committed.per_scene["run_id"] == run_id]
        with tempfile.TemporaryDirectory() as tmp:
            for split, table in scenes.groupby("split", sort=True):
                path = Path(tmp) / f"{split}.parquet"
                table.drop(columns=["run_id", "split"]).to_parquet(path, index=False)
                self.client.log_artifact(copy_id, str(path), PER_SCENE_DIR)
            if committed.panel is not None and self._holds_panel(committed, entry):
                path = Path(tmp) / Path(PANEL_ARTIFACT).name
                path.write_bytes(committed.panel)
                self.client.log_artifact(copy_id, str(path), str(Path(PANEL_ARTIFACT).parent))
        return {k: float(v) for k, v in zip(finals.key, finals.value, strict=True)}

    def _holds_panel(self, committed: Results, entry: pd.Series) -> bool:
        """Whether `entry` is the run the report takes the committed panel from: the panel table's hybrid
        run of the lowest seed (`hybrid.report.collect`)."""
        if self.table != PANEL_TABLE or entry.row != PANEL_ROW:
            return False
        runs = committed.runs
        hybrid = runs[(runs["table"] == PANEL_TABLE) & (runs["row"] == PANEL_ROW) & (runs["profile"] == entry.profile)]
        return entry.seed == min(hybrid["seed"])
