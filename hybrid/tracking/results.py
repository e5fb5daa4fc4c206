"""The study's results in the compact form committed under `results/`: the runs a report uses and what it reads
of them (final metrics, the curves it draws, the per-scene tables, the Figure-4 panel), as parquet.

`hybrid.report` writes and reads this form; `hybrid.tracking.committed` reuses the committed runs in a store
that lacks them. Both pass through the same parquet bytes, so a report from either source is the same.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from hybrid.core.files import atomic_write

RESULTS_DIR = Path("results")  # relative to the working directory, as `python -m hybrid.report` writes it
REWARD_CURVE_KEY = "rl/episode_reward"
CHECKPOINT_KEY = "checkpoint_val_minADE"  # step = agent-steps trained, value = val minADE on a fixed subset
HISTORY_KEYS = (REWARD_CURVE_KEY, CHECKPOINT_KEY)  # the metric histories a report draws
PER_SCENE_DIR = "per_scene"  # the artifact folder `hybrid.stages` logs the per-scene tables to
PANEL_ARTIFACT = "figures/fig4_dl_vs_hybrid.png"
PANEL_FILE = "fig4_dl_vs_hybrid.png"
PANEL_TABLE, PANEL_ROW = "main_table", "hybrid"  # the panel is that of the table's first hybrid run by seed
RESULT_FILES = ("runs", "metrics", "histories", "per_scene")
# a run's key (hybrid.stages): rows are reused by it, from the store or from results/
HASH_COLUMNS = ("config_hash", "reference_hash")
RUN_COLUMNS = (
    "table",
    "row",
    "seed",
    "run_id",
    "experiment_id",
    "profile",
    "data",
    "git_commit",
    "start_time",
    "end_time",
    "recording",
    *HASH_COLUMNS,
)
# a store's copy of a committed run carries the committed run's columns as tags with this prefix, so that a report
# from that store names the run, commit and times that computed it
COMMITTED_TAG_PREFIX = "committed."
COMMITTED_COLUMNS = ("run_id", "experiment_id", "git_commit", "start_time", "end_time", "recording")


@dataclass
class Results:
    """The runs a report uses and what it reads of them, as flat tables (the form of `results/`)."""

    runs: pd.DataFrame  # RUN_COLUMNS, one row per (table, row, seed)
    metrics: pd.DataFrame  # run_id, key, value: the final metrics
    histories: pd.DataFrame  # run_id, key, step, value: HISTORY_KEYS by step
    per_scene: pd.DataFrame  # run_id, split, then the per-scene table's columns (`hybrid.eval.evaluate`)
    panel: bytes | None = None  # the Figure-4 panel of PANEL_TABLE's PANEL_ROW run of the lowest seed

    @staticmethod
    def empty() -> Results:
        return Results(
            pd.DataFrame(columns=list(RUN_COLUMNS)),
            pd.DataFrame(columns=["run_id", "key", "value"]),
            pd.DataFrame(columns=["run_id", "key", "step", "value"]),
            pd.DataFrame(columns=["run_id", "split", "scene_id", "agent_id"]),
        )

    def to_bytes(self) -> dict[str, bytes]:
        """Each table as parquet, sorted, so the same results always give the same bytes."""
        orders = {
            "runs": ["table", "profile", "row", "seed"],
            "metrics": ["run_id", "key"],
            "histories": ["run_id", "key", "step"],
            "per_scene": ["run_id", "split"],
        }
        out = {}
        for name, keys in orders.items():
            frame = getattr(self, name).sort_values(keys, kind="stable").reset_index(drop=True)
            out[f"{name}.parquet"] = frame.to_parquet(index=False, compression="zstd")
        if self.panel is not None:
            out[PANEL_FILE] = self.panel
        return out

    @staticmethod
    def from_bytes(files: dict[str, bytes]) -> Results:
        frames = {name: pd.read_parquet(io.BytesIO(files[f"{name}.parquet"])) for name in RESULT_FILES}
        runs = frames["runs"]
        for column in HASH_COLUMNS:  # results/ written before runs carried their key: such a run is never reused
            if column not in runs:
                runs[column] = ""
        frames["runs"] = runs[list(RUN_COLUMNS)]
        return Results(**frames, panel=files.get(PANEL_FILE))

    def select(self, run_ids: set[str]) -> Results:
        keep = {name: getattr(self, name) for name in RESULT_FILES}
        keep = {name: frame[frame["run_id"].isin(run_ids)] for name, frame in keep.items()}
        return Results(**keep, panel=self.panel)


def merge(parts: list[Results]) -> Results:
    frames = {}
    for name in RESULT_FILES:
        pieces = [getattr(p, name) for p in parts if len(getattr(p, name))]
        frames[name] = pd.concat(pieces, ignore_index=True) if pieces else getattr(Results.empty(), name)
    panel = next((p.panel for p in parts if p.panel is not None), None)
    return Results(**frames, panel=panel)


def read_results(directory: Path) -> Results | None:
    if not all((directory / f"{name}.parquet").exists() for name in RESULT_FILES):
        return None
    files = {f"{name}.parquet": (directory / f"{name}.parquet").read_bytes() for name in RESULT_FILES}
    if (directory / PANEL_FILE).exists():
        files[PANEL_FILE] = (directory / PANEL_FILE).read_bytes()
    return Results.from_bytes(files)


def write_results(directory: Path, results: Results) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, data in results.to_bytes().items():
        atomic_write(directory / name, data)
        written.append(directory / name)
    return written


def committed_tags(entry: Mapping[str, object]) -> dict[str, str]:
    """The tags that mark a store's run as a copy of the committed run `entry` (a row of `Results.runs`)."""
    return {f"{COMMITTED_TAG_PREFIX}{column}": str(entry[column]) for column in COMMITTED_COLUMNS}


def committed_columns(tags: Mapping[str, str]) -> dict[str, object]:
    """The committed run's columns of a store's copy of it (from `committed_tags`); empty for any other run."""
    if f"{COMMITTED_TAG_PREFIX}run_id" not in tags:
        return {}
    values: dict[str, object] = {column: tags[f"{COMMITTED_TAG_PREFIX}{column}"] for column in COMMITTED_COLUMNS}
    values["start_time"], values["end_time"] = int(values["start_time"]), int(values["end_time"])
    values["recording"] = values["recording"] == "True"
    return values
