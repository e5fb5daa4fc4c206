"""Where the committed study's time went: per table and row, training beside scoring, from `results/`.

`dvc repro` runs every sweep as three one-thread jobs on the machine's cores, so a row's wall time is its time
under that load, not alone. A row's run spans its training (`dl_train_seconds`, or `rl_train_seconds`, which
includes the checkpoint evaluations `checkpoint_eval_seconds` along training) when its job trained the stage,
and otherwise only its scoring: rows that read a stage another job trained (the main table's DL rows read
Table 2's model, the hybrid reads Table 3's policy) log no training. Evaluation is the rest of the run:
rollouts or DL inference over val and test, the per-scene tables, the recordings and figures. Figures are
medians over the seeds; a table's time is its span (its first run's start to its last run's end) in each `dvc repro`
(commit) that computed some of its rows, summed.
Prints JSON: `python -m benchmarks.bench_study [--results DIR]`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

RESULTS_DIR = Path(__file__).resolve().parents[1] / "results"  # the committed results of this checkout
TRAINING_KEYS = ("dl_train_seconds", "rl_train_seconds")
CHECKPOINT_KEY = "checkpoint_eval_seconds"


def run(quick: bool = False, results: Path = RESULTS_DIR) -> dict:
    """`quick` changes nothing: the suite only reads the committed results."""
    runs_file, metrics_file = results / "runs.parquet", results / "metrics.parquet"
    if not runs_file.exists() or not metrics_file.exists():
        return {"found": False, "reason": f"no {runs_file} and {metrics_file}"}
    runs, metrics = pd.read_parquet(runs_file), pd.read_parquet(metrics_file)
    keys = [*TRAINING_KEYS, CHECKPOINT_KEY]
    wide = metrics[metrics["key"].isin(keys)].pivot(index="run_id", columns="key", values="value")
    runs = runs.set_index("run_id").join(wide.reindex(columns=keys))
    runs[keys] = runs[keys].fillna(0.0)
    runs["wall_seconds"] = (runs["end_time"] - runs["start_time"]) / 1000
    runs["training_seconds"] = runs[list(TRAINING_KEYS)].sum(axis=1)
    runs["evaluation_seconds"] = runs["wall_seconds"] - runs["training_seconds"]
    columns = ["wall_seconds", "training_seconds", CHECKPOINT_KEY, "evaluation_seconds"]
    tables: dict[str, dict] = {}
    for (table, row), group in runs.groupby(["table", "row"], sort=True):
        figures = {column: float(group[column].median()) for column in columns}
        tables.setdefault(table, {})[row] = {**figures, "seeds": len(group)}
    # a table whose rows come from several `dvc repro` runs (one commit each) spent the sum of their spans, not
    # the days between the first and the last
    spans = runs.groupby(["table", "git_commit"]).agg(start=("start_time", "min"), end=("end_time", "max"))
    seconds = ((spans["end"] - spans["start"]) / 1000).groupby(level="table").sum()
    table_seconds = {str(table): float(value) for table, value in seconds.items()}
    commits = {table: sorted(group["git_commit"].unique()) for table, group in runs.groupby("table")}
    return {
        "found": True,
        "git_commits": sorted(runs["git_commit"].unique()),
        "profile": sorted(runs["profile"].unique()),
        "first_run_to_last_seconds": float((runs["end_time"].max() - runs["start_time"].min()) / 1000),
        # dvc runs the table stages one after another, so their spans add up to the study's time even where the
        # tables of results/ come from separate `dvc repro` runs (a stage rerun alone keeps the others' runs)
        "table_seconds": table_seconds,
        "table_commits": commits,
        "tables_seconds": float(sum(table_seconds.values())),
        "tables": tables,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=RESULTS_DIR)
    print(json.dumps(run(results=parser.parse_args().results), indent=2))
