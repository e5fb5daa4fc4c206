"""Wall time of `python -m hybrid.train profile=default` by stage, read back from the MLflow store.

Rerunning the pipeline (about 7 minutes here) would take most of the benchmark's 10-minute budget, so this
suite reads the newest finished *cold* run instead: a default-profile hybrid-stage job whose DL and RL
stages both trained (they log `dl_train_seconds` and `rl_train_seconds`; a job that reused cached stage
outputs would understate the time). Make one with, e.g.,
`python -m hybrid.train work_dir=/tmp/cold/stages data.cache_dir=/tmp/cold/data`.
Prints JSON: `python -m benchmarks.bench_pipeline [--tracking-uri URI]`.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path

from mlflow.tracking import MlflowClient

from hybrid.tracking.runs import tracking_uri

EXPERIMENT = "hybrid"  # tracking.experiment of a plain `python -m hybrid.train`
ROWS = ("cv", "lane_follow", "dl", "dl_spline", "hybrid")
TARGET_SECONDS = 20 * 60


def _seconds(run) -> float:
    return (run.info.end_time - run.info.start_time) / 1000


def run(quick: bool = False, uri: str | None = None) -> dict:
    """`quick` changes nothing: the suite only reads the store."""
    uri = tracking_uri(uri)
    if uri.startswith("sqlite:///") and not Path(uri.removeprefix("sqlite:///")).exists():
        return {"found": False, "reason": f"no MLflow store at {uri}"}  # opening one would create it
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name(EXPERIMENT)
    if experiment is None:
        return {"found": False, "reason": f"no experiment {EXPERIMENT!r} in {uri}"}
    children = client.search_runs(
        [experiment.experiment_id],
        filter_string="tags.profile = 'default' and tags.stage = 'hybrid' and attributes.status = 'FINISHED'",
        max_results=5000,
    )
    jobs: dict[str, dict] = defaultdict(dict)
    for child in children:
        parent = child.data.tags.get("mlflow.parentRunId")
        if parent:
            jobs[parent][child.data.tags.get("row")] = child
    cold = [
        parent
        for parent, rows in jobs.items()
        if set(ROWS) <= set(rows)
        and "dl_train_seconds" in rows["dl"].data.metrics
        and "rl_train_seconds" in rows["hybrid"].data.metrics
    ]
    if not cold:
        return {"found": False, "reason": "no finished cold default-profile `python -m hybrid.train` job in the store"}
    newest = max(cold, key=lambda parent: jobs[parent]["cv"].info.start_time)
    job, rows = client.get_run(newest), jobs[newest]
    return {
        "found": True,
        "job_run_id": newest,
        "started": datetime.fromtimestamp(job.info.start_time / 1000, timezone.utc).isoformat(timespec="seconds"),
        "git_commit": rows["cv"].data.tags.get("git_commit", "unknown"),
        "total_seconds": _seconds(job),
        "row_seconds": {row: _seconds(rows[row]) for row in ROWS},
        "dl_train_seconds": rows["dl"].data.metrics["dl_train_seconds"],
        "rl_train_seconds": rows["hybrid"].data.metrics["rl_train_seconds"],
        "target_seconds": TARGET_SECONDS,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracking-uri", default=None)
    print(json.dumps(run(uri=parser.parse_args().tracking_uri), indent=2))
