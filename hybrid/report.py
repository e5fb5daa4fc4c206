"""`python -m hybrid.report`: the paper's tables, claims and figures, rebuilt into `reports/`.

What a table holds (its rows, columns, the paper's numbers and the claims it tests) lives in
`ablations/*.yaml`. The runs come from the MLflow store (`search_runs` by experiment and the `ablation` tag)
when it holds the table's runs, and from the committed `results/` otherwise; a report built from the store
exports what it used to `results/` (parquet: the runs, their final metrics, the curves the report draws, the
per-scene tables and the Figure-4 panel), so that a fresh clone rebuilds `reports/` byte for byte. Both
sources pass through the same parquet bytes, so the two paths cannot drift apart. Every file is written to a
temporary name and renamed, so a failed report never leaves a half-written file behind.

Claims are decided by a paired hierarchical bootstrap over seeds and val scenes (`paired_bootstrap`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from mlflow.tracking import MlflowClient

from hybrid.core.errors import UserError, exit_on_user_error
from hybrid.core.files import atomic_write
from hybrid.eval.evaluate import MEAN_NAMES, WEIGHT_PREFIX, agent_columns, scene_columns
from hybrid.tracking.results import (
    CHECKPOINT_KEY,
    HASH_COLUMNS,
    HISTORY_KEYS,
    PANEL_ARTIFACT,
    PANEL_FILE,
    PANEL_ROW,
    PANEL_TABLE,
    PER_SCENE_DIR,
    RESULTS_DIR,
    REWARD_CURVE_KEY,
    RUN_COLUMNS,
    Results,
    committed_columns,
    merge,
    read_results,
    write_results,
)
from hybrid.tracking.runs import RECORDING_ARTIFACT, open_client, sqlite_path, tracking_uri

ABLATIONS_DIR = Path(__file__).resolve().parents[1] / "ablations"
HIGHER_IS_BETTER = ("DAC", "DAC_all", "feasible_rate", "goal_reach_rate")
CHECKPOINT_SCENES_KEY = "checkpoint_val_scenes"  # optional: the size of that subset, for the claim's n_scenes
BOOTSTRAP_REPLICATES = 2000
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95
# the minimum detectable effect: the true effect a two-sided 5% test detects with 80% power, given the
# bootstrap standard error of the design: (z_0.975 + z_0.80) × SE
MDE_FACTOR = 1.959964 + 0.841621


def load_specs(directory: Path = ABLATIONS_DIR) -> list[dict]:
    return [yaml.safe_load(path.read_text()) for path in sorted(directory.glob("*.yaml"))]


def collect(client: MlflowClient, spec: dict, profile: str | None = None) -> Results:
    """The newest finished run of each (row, seed) of the table's ablation, within one profile: `profile`
    if given, else the profile of the table's newest finished run (so that two scales never mix in a cell)."""
    experiment = client.get_experiment_by_name(spec["experiment"])
    if experiment is None:
        return Results.empty()
    runs = client.search_runs(
        [experiment.experiment_id],
        filter_string=f"tags.ablation = '{spec['name']}' and attributes.status = 'FINISHED'"
        + (f" and tags.profile = '{profile}'" if profile else ""),
        max_results=50_000,
        order_by=["attributes.start_time DESC"],
    )
    runs = [run for run in runs if any(k.startswith("val_") for k in run.data.metrics)]
    if not runs:
        return Results.empty()
    chosen_profile = profile or runs[0].data.tags.get("profile", "?")
    newest: dict[tuple[str, str], object] = {}
    for run in runs:
        tags = run.data.tags
        key = (tags.get("row", "?"), tags.get("seed", "?"))
        if tags.get("profile", "?") == chosen_profile and key not in newest:
            newest[key] = run
    rows, metrics, histories, scenes = [], [], [], []
    panel = None
    for (row, seed), run in sorted(newest.items()):
        store_id, tags = run.info.run_id, run.data.tags
        entry = {
            "table": spec["name"],
            "row": row,
            "seed": seed,
            "run_id": store_id,
            "experiment_id": experiment.experiment_id,
            "profile": chosen_profile,
            "data": tags.get("data", "?"),
            "git_commit": tags.get("git_commit", "?"),
            "start_time": int(run.info.start_time),
            "end_time": int(run.info.end_time or run.info.start_time),
            "recording": any(a.path == RECORDING_ARTIFACT for a in client.list_artifacts(store_id, "rerun")),
            **{column: tags.get(column, "") for column in HASH_COLUMNS},
        }
        entry.update(committed_columns(tags))  # a copy of a committed run is reported as that run
        rows.append(entry)
        run_id = entry["run_id"]
        metrics += [{"run_id": run_id, "key": k, "value": float(v)} for k, v in sorted(run.data.metrics.items())]
        for key in HISTORY_KEYS:
            for m in client.get_metric_history(store_id, key):
                histories.append({"run_id": run_id, "key": key, "step": int(m.step), "value": float(m.value)})
        scenes += [table.assign(run_id=run_id) for table in per_scene_tables(client, store_id)]
        if spec["name"] == PANEL_TABLE and row == PANEL_ROW and panel is None:
            panel = download_panel(client, store_id)
    per_scene = pd.concat(scenes, ignore_index=True) if scenes else Results.empty().per_scene
    results = Results(
        pd.DataFrame(rows, columns=list(RUN_COLUMNS)),
        pd.DataFrame(metrics, columns=["run_id", "key", "value"]),
        pd.DataFrame(histories, columns=["run_id", "key", "step", "value"]),
        per_scene,
        panel,
    )
    return Results.from_bytes(results.to_bytes())  # the same bytes as results/ will hold


def per_scene_tables(client: MlflowClient, run_id: str) -> list[pd.DataFrame]:
    tables = []
    for artifact in client.list_artifacts(run_id, PER_SCENE_DIR):
        if not artifact.path.endswith(".parquet"):
            continue
        with tempfile.TemporaryDirectory() as tmp:
            table = pd.read_parquet(client.download_artifacts(run_id, artifact.path, tmp))
        split = Path(artifact.path).stem
        tables.append(pd.concat([pd.DataFrame({"run_id": run_id, "split": split}, index=table.index), table], axis=1))
    return tables


def download_panel(client: MlflowClient, run_id: str) -> bytes | None:
    """The Figure-4-style panel drawn by the hybrid stage, if the run logged it."""
    if PANEL_ARTIFACT not in [a.path for a in client.list_artifacts(run_id, "figures")]:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        return Path(client.download_artifacts(run_id, PANEL_ARTIFACT, tmp)).read_bytes()


def from_results(results: Results | None, spec: dict, profile: str | None) -> Results:
    """The table's runs in `results/` (of `profile`, else of the newest profile there)."""
    if results is None:
        return Results.empty()
    runs = results.runs[results.runs["table"] == spec["name"]]
    if profile:
        runs = runs[runs["profile"] == profile]
    elif len(runs):
        runs = runs[runs["profile"] == runs.sort_values("start_time")["profile"].iloc[-1]]
    selected = results.select(set(runs["run_id"]))
    selected.runs = runs
    if spec["name"] != PANEL_TABLE:
        selected.panel = None
    return selected


# ---- tables ------------------------------------------------------------------------------------
@dataclass
class Cell:
    values: list[float]

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return float(np.mean(self.values))

    @property
    def std(self) -> float:
        return float(np.std(self.values, ddof=1)) if self.n > 1 else 0.0


@dataclass
class TableData:
    spec: dict
    results: Results = field(default_factory=Results.empty)

    @property
    def runs(self) -> pd.DataFrame:
        return self.results.runs

    @property
    def row_keys(self) -> list[str]:
        if self.spec.get("rows_from_runs"):
            return sorted(set(self.runs["row"]))
        return [row["key"] for row in self.spec["rows"]]

    def label(self, row: str) -> str:
        for spec_row in self.spec.get("rows", []):
            if spec_row["key"] == row:
                return spec_row["label"]
        return row

    def paper(self, row: str, column: str) -> float | None:
        for spec_row in self.spec.get("rows", []):
            if spec_row["key"] == row:
                return (spec_row.get("paper") or {}).get(column)
        return None

    def seeds(self, row: str) -> list[str]:
        return self.runs[self.runs["row"] == row]["seed"].tolist()

    def run_id(self, row: str, seed: str) -> str | None:
        match = self.runs[(self.runs["row"] == row) & (self.runs["seed"] == seed)]
        return match["run_id"].iloc[0] if len(match) else None

    def cell(self, row: str, key: str) -> Cell | None:
        """`key` (a logged metric, e.g. `val_minADE`) over the row's seeds; None where no run logs it."""
        run_ids = self.runs[self.runs["row"] == row]["run_id"]
        metrics = self.results.metrics
        values = metrics[metrics["run_id"].isin(run_ids) & (metrics["key"] == key)]["value"].tolist()
        return Cell(values) if values else None

    def has_split(self, split: str) -> bool:
        keys = set(self.results.metrics["key"])
        return any(f"{split}_{c}" in keys for c in self.spec["columns"])

    @property
    def data_sources(self) -> list[str]:
        return sorted(set(self.runs["data"]))

    def paper_source(self) -> dict:
        return self.spec.get("paper_source") or {}

    def delta_allowed(self, split: str) -> bool:
        """A Δ only where our runs are on the paper's dataset and split: never across datasets."""
        source = self.paper_source()
        return bool(source) and self.data_sources == [source.get("data")] and split == source.get("split")

    def paper_label(self) -> str:
        return f"paper, {self.paper_source()['label']}" if self.paper_source().get("label") else "paper"

    def has_paper(self, column: str) -> bool:
        return any(self.paper(r, column) is not None for r in self.row_keys)


def format_cell(cell: Cell | None) -> str:
    if cell is None:
        return "—"
    spread = f" ± {cell.std:.3f}" if cell.n > 1 else ""
    return f"{cell.mean:.3f}{spread} (n={cell.n})"


def markdown_block(table: TableData, split: str) -> list[str]:
    columns = table.spec["columns"]
    delta = table.delta_allowed(split)
    header = ["row"]
    for column in columns:
        header.append(f"{column} (ours)")
        if table.has_paper(column):
            header.append(f"{column} ({table.paper_label()})")
            if delta:
                header.append("Δ")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in table.row_keys:
        cells = [table.label(row)]
        for column in columns:
            ours = table.cell(row, f"{split}_{column}")
            cells.append(format_cell(ours))
            if table.has_paper(column):
                paper = table.paper(row, column)
                cells.append("—" if paper is None else f"{paper:.3f}")
                if delta:
                    cells.append("—" if paper is None or ours is None else f"{ours.mean - paper:+.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def markdown_table(table: TableData) -> str:
    spec = table.spec
    lines = [f"# {spec['title']}", "", f"Command: `{spec['command']}`", ""]
    source = table.paper_source()
    data = ", ".join(f"`{d}`" for d in table.data_sources)
    if table.spec.get("data_variant"):  # a preset of the same generator: the runs' data tag names the generator
        data += f" ({table.spec['data_variant']})"
    if source and not table.delta_allowed(source.get("split", "")):
        lines += [
            f"Our runs are on data {data}; the paper's values are on {source.get('label', source.get('data'))}, "
            "so they stand beside ours as context and no difference (Δ) is computed.",
            "",
        ]
    lines += ["## val", "", *markdown_block(table, "val")]
    if table.has_split("test"):
        lines += ["", "## test", "", *markdown_block(table, "test")]
    lines += [
        "",
        "Cells are mean ± sample std over seeds (n = number of seeds); — a metric the row does not log. "
        "Δ = ours − paper, only where our runs are on the paper's dataset and split.",
    ]
    return "\n".join(lines + runs_index(table)) + "\n"


def runs_index(table: TableData) -> list[str]:
    """The MLflow runs behind each row (one per seed) and which of them hold a rerun recording, so a
    reader goes from a number to its run (`mlflow ui`) and its rollouts (`mlflow artifacts download`)."""
    if not len(table.runs):
        return []
    experiment = table.runs["experiment_id"].iloc[0]
    lines = [
        "",
        f"Runs (MLflow experiment `{table.spec['experiment']}`, id {experiment}); a run marked "
        f"rrd holds `{RECORDING_ARTIFACT}`: `mlflow artifacts download -r <run id> -a {RECORDING_ARTIFACT}`.",
        "",
    ]
    for row in table.row_keys:
        runs = table.runs[table.runs["row"] == row]
        if not len(runs):
            continue
        entries = [
            f"seed {seed} `{run_id}`" + (" rrd" if recording else "")
            for seed, run_id, recording in zip(runs["seed"], runs["run_id"], runs["recording"], strict=True)
        ]
        lines.append(f"- {table.label(row)}: " + " · ".join(entries))
    return lines


def latex_table(table: TableData) -> str:
    spec = table.spec
    columns = spec["columns"]
    lines = [
        "\\begin{table}",
        "\\begin{center}",
        "\\begin{tabular}{|l|" + "c|" * len(columns) + "}",
        "\\hline",
        "Row & " + " & ".join(c.replace("_", "\\_") for c in columns) + " \\\\",
        "\\hline\\hline",
    ]
    for row in table.row_keys:
        cells = []
        for column in columns:
            ours = table.cell(row, f"val_{column}")
            paper = table.paper(row, column)
            text = "--" if ours is None else f"{ours.mean:.3f}$\\pm${ours.std:.3f}"
            if paper is not None:
                text += f" ({paper:.3f})"
            cells.append(text)
        label = table.label(row).replace("_", "\\_").replace("|", "/")
        lines.append(f"{label} & " + " & ".join(cells) + " \\\\")
    lines += [
        "\\hline",
        "\\end{tabular}",
        "\\end{center}",
        f"\\caption{{{spec['title']}. Ours (val, data {', '.join(table.data_sources)}): mean$\\pm$std over seeds; "
        f"in parentheses the {table.paper_label()} value.}}",
        "\\end{table}",
    ]
    return "\n".join(lines) + "\n"


# ---- the paired hierarchical bootstrap ----------------------------------------------------------
@dataclass
class Effect:
    effect: float
    ci_low: float
    ci_high: float
    se: float
    n_seeds: int
    n_scenes: int

    @property
    def mde(self) -> float:
        return MDE_FACTOR * self.se

    @property
    def verdict(self) -> str:
        return verdict_of(self.ci_low, self.ci_high)


def verdict_of(ci_low: float, ci_high: float) -> str:
    if ci_low > 0:
        return "replicated"
    if ci_high < 0:
        return "contradicted"
    return "inconclusive"


def paired_bootstrap(
    better: tuple[np.ndarray, np.ndarray],
    worse: tuple[np.ndarray, np.ndarray],
    sign: float,
    replicates: int = BOOTSTRAP_REPLICATES,
    seed: int = BOOTSTRAP_SEED,
) -> Effect:
    """Effect `sign × (mean(better) − mean(worse))` with its 95% percentile interval.

    Each arm is `(numerator, count)`, both `[seeds, scenes]`, paired cell by cell: the mean of an arm is
    Σ numerator / Σ count (an agent-level metric: the sum over a scene's agents and their count; a pooled
    scene-level rate: rate × its count). A replicate draws the seeds with replacement, then the scenes with
    replacement, once, for every drawn seed (every seed is scored on the same val scenes, so the scene draw
    is shared: the scenes' spread counts once, not once per seed), and the same draw for both arms.
    """
    num_b, cnt_b = (np.asarray(x, float) for x in better)
    num_w, cnt_w = (np.asarray(x, float) for x in worse)
    seeds, scenes = num_b.shape
    point = sign * (num_b.sum() / cnt_b.sum() - num_w.sum() / cnt_w.sum())
    rng = np.random.default_rng(seed)
    seed_weights = rng.multinomial(seeds, np.full(seeds, 1 / seeds), size=replicates).astype(float)
    scene_weights = rng.multinomial(scenes, np.full(scenes, 1 / scenes), size=replicates).astype(float)

    def arm(num: np.ndarray, cnt: np.ndarray) -> np.ndarray:
        total = np.einsum("bs,sc,bc->b", seed_weights, num, scene_weights)
        count = np.einsum("bs,sc,bc->b", seed_weights, cnt, scene_weights)
        with np.errstate(invalid="ignore", divide="ignore"):
            return total / count

    draws = sign * (arm(num_b, cnt_b) - arm(num_w, cnt_w))
    draws = draws[np.isfinite(draws)]
    tail = 100 * (1 - CONFIDENCE) / 2
    low, high = np.percentile(draws, [tail, 100 - tail])
    return Effect(float(point), float(low), float(high), float(np.std(draws, ddof=1)), seeds, scenes)


def scene_sums(table: pd.DataFrame, metric: str) -> pd.DataFrame | None:
    """Per scene of one run's per-scene table: (numerator, count) of `metric`, by the table's convention
    (`hybrid.eval.evaluate`); None when the table does not hold the metric."""
    column = {mean: col for col, mean in MEAN_NAMES.items()}.get(metric, metric)
    if column not in table.columns or table[column].isna().all():
        return None
    if column in scene_columns(table):
        first = table.drop_duplicates("scene_id").set_index("scene_id", drop=False)
        count = first[WEIGHT_PREFIX + column].fillna(0.0).astype(float)
        rate = first[column].astype(float).fillna(0.0)
        return pd.DataFrame({"num": rate * count, "cnt": count}, index=first.index)
    if column not in agent_columns(table):
        return None
    values = table[column].astype(float)
    grouped = pd.DataFrame({"scene_id": table["scene_id"], "num": values.fillna(0.0), "cnt": values.notna()})
    sums = grouped.groupby("scene_id", sort=False)[["num", "cnt"]].sum()
    return sums.astype(float)


# ---- claims -------------------------------------------------------------------------------------
@dataclass
class Verdict:
    claim: str
    verdict: str
    metric: str
    effect: float | None
    ci_low: float | None
    ci_high: float | None
    n_seeds: int
    n_scenes: int | None
    mde: float | None = None
    table: str = ""
    better: str = ""
    worse: str = ""
    reason: str = ""  # why the verdict is inconclusive without an interval, or what the effect measures
    evidence: str = ""
    target: float | None = None  # the common val minADE of a training-speed claim

    def as_json(self) -> dict:
        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else round(float(x), 6)

        return {
            "claim": self.claim,
            "verdict": self.verdict,
            "metric": self.metric,
            "effect": num(self.effect),
            "ci_low": num(self.ci_low),
            "ci_high": num(self.ci_high),
            "n_seeds": self.n_seeds,
            "n_scenes": self.n_scenes,
            "mde": num(self.mde),
            "table": self.table,
            "better": self.better,
            "worse": self.worse,
            "reason": self.reason,
        }


def higher_is_better(claim: dict) -> bool:
    return bool(claim.get("higher_is_better", claim["metric"] in HIGHER_IS_BETTER))


def arm_name(row: str, split: str) -> str:
    return row if split == "val" else f"{row} ({split.removeprefix('val_')})"


def claim_applies(table: TableData, claim: dict) -> bool:
    """A claim is listed only when the spec has both of its rows (rows another engineer adds later bring
    their claims with them)."""
    if table.spec.get("rows_from_runs"):
        return True
    keys = set(table.row_keys)
    return claim["better"] in keys and claim["worse"] in keys


def paired_claim(table: TableData, claim: dict) -> Verdict:
    metric = claim["metric"]
    better_split, worse_split = claim.get("better_split", "val"), claim.get("worse_split", "val")
    verdict = Verdict(
        claim["claim"],
        "inconclusive",
        metric,
        None,
        None,
        None,
        0,
        None,
        table=table.spec["name"],
        better=arm_name(claim["better"], better_split),
        worse=arm_name(claim["worse"], worse_split),
    )
    per_scene = table.results.per_scene
    arms, absent = [], []
    for row, split in ((claim["better"], better_split), (claim["worse"], worse_split)):
        by_seed = {}
        for seed in table.seeds(row):
            rows = per_scene[(per_scene["run_id"] == table.run_id(row, seed)) & (per_scene["split"] == split)]
            sums = scene_sums(rows.dropna(axis=1, how="all"), metric) if len(rows) else None
            if sums is not None:
                by_seed[seed] = sums
        if not by_seed:
            absent.append(arm_name(row, split))
        arms.append(by_seed)
    if absent:
        verdict.reason = (
            f"no per-scene results logged for {', '.join(absent)} (runs from before per-scene logging, or a row "
            f"that does not log {metric}): rerun them"
        )
        return verdict
    seeds = sorted(set(arms[0]) & set(arms[1]), key=lambda s: (len(s), s))
    if not seeds:
        verdict.reason = "the two rows share no seed"
        return verdict
    scenes = [s for s in arms[0][seeds[0]].index if all(s in arm[seed].index for arm in arms for seed in seeds)]
    if not scenes:
        verdict.reason = "the two rows share no scored scene"
        return verdict
    stacked = [
        (np.stack([arm[s].loc[scenes, "num"] for s in seeds]), np.stack([arm[s].loc[scenes, "cnt"] for s in seeds]))
        for arm in arms
    ]
    effect = paired_bootstrap(stacked[0], stacked[1], 1.0 if higher_is_better(claim) else -1.0)
    means = [num.sum() / cnt.sum() for num, cnt in stacked]
    verdict.verdict = effect.verdict
    verdict.effect, verdict.ci_low, verdict.ci_high = effect.effect, effect.ci_low, effect.ci_high
    verdict.n_seeds, verdict.n_scenes, verdict.mde = effect.n_seeds, effect.n_scenes, effect.mde
    digits = decimals(*means)
    verdict.evidence = f"{verdict.better} {means[0]:.{digits}f} vs {verdict.worse} {means[1]:.{digits}f}"
    return verdict


def steps_to_target(curve: np.ndarray, target: float) -> tuple[float, bool]:
    """Agent-steps of the first checkpoint at or below `target` (minADE), and whether it got there; a run
    that never does counts with its last checkpoint (a lower bound)."""
    reached = np.flatnonzero(curve[:, 1] <= target)
    return (float(curve[reached[0], 0]), True) if reached.size else (float(curve[-1, 0]), False)


def training_speed_claim(table: TableData, claim: dict) -> Verdict:
    """Agent-steps each row needs to reach a common val minADE on the fixed checkpoint subset.

    The common target is the worse of the two rows' final values (the seed mean of each row's last
    checkpoint), which both rows reach on average; the effect is steps(worse) − steps(better), positive when
    `better` (kinematics) gets there sooner, with a 95% interval from resampling the seeds both rows share.
    """
    verdict = Verdict(
        claim["claim"],
        "inconclusive",
        claim["metric"],
        None,
        None,
        None,
        0,
        None,
        table=table.spec["name"],
        better=claim["better"],
        worse=claim["worse"],
    )
    curves = [checkpoint_curves(table, claim[side]) for side in ("better", "worse")]
    seeds = sorted(set(curves[0]) & set(curves[1]), key=lambda s: (len(s), s))
    if not seeds:
        verdict.reason = "no checkpoint evaluations logged"
        return verdict
    target = max(np.mean([curves[i][s][-1, 1] for s in seeds]) for i in (0, 1))
    steps, reached = [], 0
    for arm in curves:
        row_steps = []
        for s in seeds:
            value, got_there = steps_to_target(arm[s], target)
            row_steps.append(value)
            reached += got_there
        steps.append(np.array(row_steps))
    ones = np.ones((len(seeds), 1))
    effect = paired_bootstrap((steps[1][:, None], ones), (steps[0][:, None], ones), 1.0)
    verdict.verdict = effect.verdict
    verdict.effect, verdict.ci_low, verdict.ci_high = effect.effect, effect.ci_low, effect.ci_high
    verdict.n_seeds, verdict.mde = effect.n_seeds, effect.mde
    subset = table.cell(claim["better"], CHECKPOINT_SCENES_KEY)
    verdict.n_scenes = int(subset.mean) if subset is not None else None
    verdict.target = float(target)
    verdict.reason = f"agent-steps to val minADE {target:.3f} (the worse final checkpoint of the two rows)"
    if reached < 2 * len(seeds):
        verdict.reason += f"; {2 * len(seeds) - reached} runs never reach it and count with their last checkpoint"
    verdict.evidence = f"{claim['better']} {steps[0].mean():.0f} vs {claim['worse']} {steps[1].mean():.0f} agent-steps"
    return verdict


def checkpoint_curves(table: TableData, row: str) -> dict[str, np.ndarray]:
    histories = table.results.histories
    out = {}
    for seed in table.seeds(row):
        points = histories[(histories["run_id"] == table.run_id(row, seed)) & (histories["key"] == CHECKPOINT_KEY)]
        if len(points):
            out[seed] = points.sort_values("step")[["step", "value"]].to_numpy(float)
    return out


def claims(tables: dict[str, TableData]) -> list[Verdict]:
    """Every claim of every table's spec (`claims:` in ablations/*.yaml) whose rows the spec has."""
    out = []
    for table in tables.values():
        for claim in table.spec.get("claims", []):
            if not claim_applies(table, claim):
                continue
            kind = claim.get("kind", "paired")
            out.append(training_speed_claim(table, claim) if kind == "steps_to_target" else paired_claim(table, claim))
    return out


# ---- figures ----------------------------------------------------------------------------------
def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bar_chart(table: TableData, column: str, path: Path) -> None:
    plt = pyplot()
    cells = {r: table.cell(r, f"val_{column}") for r in table.row_keys}
    rows = [r for r, c in cells.items() if c is not None]
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * max(len(rows), 1), 3.4))
    means = [cells[r].mean for r in rows]
    stds = [cells[r].std for r in rows]
    ax.bar(range(len(rows)), means, yerr=stds, capsize=4, color="#4c72b0", label="ours (mean ± std)")
    papers = [table.paper(r, column) for r in rows]
    if any(p is not None for p in papers):
        xs = [i for i, p in enumerate(papers) if p is not None]
        ax.scatter(xs, [papers[i] for i in xs], color="#dd8452", zorder=3, marker="D", label=table.paper_label())
    ax.set_xticks(range(len(rows)), rows, rotation=25, ha="right", fontsize=8)
    ax.set_ylabel(column)
    ax.set_title(f"{table.spec['name']}: {column}", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def curve_figure(curves: dict[str, list[np.ndarray]], path: Path, ylabel: str, title: str, target=None) -> None:
    """One colour per row (every seed's curve), solid where the row drives the kinematic model; the legend sits
    right of the axes so that it hides no curve, and each target line is labelled at the left edge."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    colors = plt.get_cmap("tab10").colors
    for index, (row, row_curves) in enumerate(sorted(curves.items())):
        for i, curve in enumerate(row_curves):
            ax.plot(
                curve[:, 0],
                curve[:, 1],
                color=colors[index % len(colors)],
                alpha=0.8,
                linestyle="-" if "_kin" in row else "--",
                label=row if i == 0 else None,
            )
    left = ax.get_xlim()[0]
    for label, value in (target or {}).items():
        ax.axhline(value, color="black", linewidth=0.8, linestyle=":")
        ax.annotate(label, (left, value), xytext=(4, 2), textcoords="offset points", fontsize=7, va="bottom")
    ax.set_xlabel("agent-steps trained")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def save_figure(fig, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120, metadata={"Software": None})
    os.replace(tmp, path)


def history_curves(table: TableData, key: str) -> dict[str, list[np.ndarray]]:
    curves: dict[str, list[np.ndarray]] = {}
    histories = table.results.histories
    for row in table.row_keys:
        for seed in table.seeds(row):
            points = histories[(histories["run_id"] == table.run_id(row, seed)) & (histories["key"] == key)]
            if len(points):
                curves.setdefault(row, []).append(points.sort_values("step")[["step", "value"]].to_numpy(float))
    return curves


# ---- writing ------------------------------------------------------------------------------------
def write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, text.encode())


def fmt(x: float | None, digits: int = 3) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:+.{digits}f}"


def decimals(*values: float | None) -> int:
    """Decimals that show two significant digits of the largest of `values`, at least 3: a collision rate of
    0.002 and its interval would otherwise all print as 0.000."""
    scale = max((abs(v) for v in values if v is not None and math.isfinite(v)), default=0.0)
    return 3 if scale == 0.0 else max(3, 1 - math.floor(math.log10(scale)))


def claims_markdown(verdicts: list[Verdict], tables: dict[str, TableData]) -> str:
    lines = [
        "# The paper's claims, tested",
        "",
        "| claim | verdict | metric | effect [95% CI] | MDE (80% power) | seeds | scenes | means / note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in verdicts:
        digits = decimals(v.effect, v.ci_low, v.ci_high, v.mde)
        interval = (
            f"{fmt(v.effect, digits)} [{fmt(v.ci_low, digits)}, {fmt(v.ci_high, digits)}]"
            if v.effect is not None
            else "—"
        )
        note = "; ".join(x for x in (v.evidence, v.reason) if x)
        mde = "—" if v.mde is None else f"{v.mde:.{digits}f}"
        scenes = "—" if v.n_scenes is None else str(v.n_scenes)
        lines.append(
            f"| {v.claim} | **{v.verdict}** | {v.metric} | {interval} | {mde} | {v.n_seeds} | {scenes} | {note} |"
        )
    lines += [
        "",
        "How a verdict is decided: the effect is signed so that the paper's direction is positive (for a metric "
        "where lower is better, worse row − better row). Its 95% interval is a percentile interval of a paired "
        f"hierarchical bootstrap ({BOOTSTRAP_REPLICATES} replicates, seed {BOOTSTRAP_SEED}): each replicate draws "
        "the seeds both rows share with replacement, then the val scenes with replacement (one draw for every "
        "seed, as every seed is scored on the same scenes), the same draw for both rows. `replicated`: the interval "
        "lies above 0; `contradicted`: below 0; `inconclusive`: it holds 0. MDE is the smallest true effect this "
        "design detects with 80% power in a two-sided 5% test, (1.96 + 0.84) × the bootstrap standard error: an "
        "inconclusive claim with an MDE larger than the effect the paper reports says the design is too small, not "
        "that the effect is absent. The training-speed claims compare the agent-steps each row needs to reach a "
        "common val minADE on the checkpoint subset (seeds resampled).",
    ]
    stale = sorted(
        f"{t.spec['name']}/{row}"
        for t in tables.values()
        for row in set(t.runs["row"])
        if not set(t.runs[t.runs["row"] == row]["run_id"]) & set(t.results.per_scene["run_id"])
    )
    if stale:
        lines += [
            "",
            "Rows whose runs hold no per-scene results (logged before per-scene tables existed; their "
            "claims are inconclusive until they are rerun): " + ", ".join(stale) + ".",
        ]
    return "\n".join(lines) + "\n"


def claims_json(verdicts: list[Verdict]) -> str:
    return json.dumps([v.as_json() for v in verdicts], indent=2) + "\n"


class MissingRuns(UserError):
    """Neither the store nor results/ holds finished runs for what was asked."""

    exit_code = 6
    hint = "run the table's sweep first (see the README's command table), or pass the --tracking-uri that holds it"


def load_tables(
    uri: str, specs: list[dict], profile: str | None, results_dir: Path
) -> tuple[dict[str, TableData], list[str]]:
    """Each table from the store when it holds the table's runs, else from `results_dir`; the names of the
    tables that came from the store. Stops (MissingRuns) naming every row that neither source holds."""
    database = sqlite_path(uri)
    client = None if database is not None and not database.exists() else open_client(uri)  # no store: no new one
    committed = read_results(results_dir)
    tables, from_store, missing = {}, [], []
    for spec in specs:
        results = collect(client, spec, profile) if client is not None else Results.empty()
        if len(results.runs):
            from_store.append(spec["name"])
        else:
            results = from_results(committed, spec, profile)
        table = TableData(spec, results)
        tables[spec["name"]] = table
        rows = set(results.runs["row"])
        absent = [] if spec.get("rows_from_runs") and rows else [r for r in table.row_keys if r not in rows]
        if not table.row_keys:
            absent = ["(any row)"]
        missing += [f"{spec['name']}/{row}" for row in absent]
    if missing:
        raise MissingRuns(
            f"no finished runs (profile {profile or 'any'}) in {uri} or in {results_dir}/ for: {', '.join(missing)}"
        )
    return tables, from_store


def export_results(results_dir: Path, tables: dict[str, TableData], from_store: list[str]) -> list[Path]:
    """results/ holds what the report used: the tables taken from the store replace their earlier copy
    (same table and profile); the other tables' copies stay."""
    if not from_store:
        return []
    fresh = merge([tables[name].results for name in from_store])
    committed = read_results(results_dir)
    parts = [fresh]
    if committed is not None:
        replaced = set(zip(fresh.runs["table"], fresh.runs["profile"], strict=True))
        keep = committed.runs[
            [(t, p) not in replaced for t, p in zip(committed.runs["table"], committed.runs["profile"], strict=True)]
        ]
        kept = committed.select(set(keep["run_id"]))
        kept.runs = keep
        if fresh.panel is not None:
            kept.panel = None
        parts.append(kept)
    return write_results(results_dir, merge(parts))


def generate(
    out: Path,
    uri: str,
    command: str,
    profile: str | None = None,
    results_dir: Path = RESULTS_DIR,
    only: list[str] | None = None,
) -> list[Path]:
    specs = [spec for spec in load_specs() if only is None or spec["name"] in only]
    tables, from_store = load_tables(uri, specs, profile, results_dir)
    export_results(results_dir, tables, from_store)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for table in tables.values():
        base = out / table.spec["report"]
        write_text(base.with_suffix(".md"), markdown_table(table))
        write_text(base.with_suffix(".tex"), latex_table(table))
        written += [base.with_suffix(".md"), base.with_suffix(".tex")]
        for column in table.spec["columns"][:2]:
            if any(table.cell(r, f"val_{column}") is not None for r in table.row_keys):
                figure = out / "figures" / f"{table.spec['report']}_{column}.png"
                bar_chart(table, column, figure)
                written.append(figure)
    verdicts = claims(tables)
    rl = tables.get("rl_table")
    if rl is not None:
        written += rl_figures(rl, verdicts, out / "figures")
    write_text(out / "claims.md", claims_markdown(verdicts, tables))
    write_text(out / "claims.json", claims_json(verdicts))
    written += [out / "claims.md", out / "claims.json"]
    main = tables.get("main_table")
    if main is not None and main.results.panel is not None:
        atomic_write(out / "figures" / PANEL_FILE, main.results.panel)
        written.append(out / "figures" / PANEL_FILE)
    write_text(out / "README.md", index_markdown(tables, written, out, command))
    return written


def rl_figures(rl: TableData, verdicts: list[Verdict], figures: Path) -> list[Path]:
    written = []
    rewards = history_curves(rl, REWARD_CURVE_KEY)
    if rewards:
        path = figures / "rl_training_curves.png"
        title = "RL reward curves (solid: kinematics)\nthe two rewards differ, so not a speed comparison"
        curve_figure(rewards, path, "mean episode reward", title)
        written.append(path)
    checkpoints = history_curves(rl, CHECKPOINT_KEY)
    if checkpoints:
        targets = {}
        for v in verdicts:
            if v.table == "rl_table" and v.target is not None:
                targets[f"target {v.better} vs {v.worse}"] = v.target
        path = figures / "rl_steps_to_target.png"
        title = "val minADE of checkpoints (fixed subset) against agent-steps\ndotted: the common targets"
        curve_figure(checkpoints, path, "val minADE (checkpoint subset)", title, targets)
        written.append(path)
    return written


def index_markdown(tables: dict[str, TableData], written: list[Path], out: Path, command: str) -> str:
    runs = pd.concat([t.runs for t in tables.values()], ignore_index=True)
    newest = int(runs["end_time"].max()) if len(runs) else 0
    date = datetime.fromtimestamp(newest / 1000, tz=timezone.utc).strftime("%Y-%m-%d") if newest else "no runs"
    commits = ", ".join(f"`{c}`" for c in sorted(set(runs["git_commit"]))) or "none"
    lines = [
        "# reports/",
        "",
        "Generated by `hybrid.report` from the MLflow store or, where it lacks the runs, from `results/` "
        "(which a report from the store rewrites); do not edit by hand.",
        "",
        f"- command: `{command}`",
        f"- git commit of the runs used: {commits}",
        f"- date of the newest run used: {date}",
        f"- profile of the runs used: {', '.join(sorted(set(runs['profile']))) or 'none'}",
        f"- data of the runs used: {', '.join(sorted(set(runs['data']))) or 'none'}",
        "",
        "| file | what |",
        "|---|---|",
    ]
    for path in sorted(set(written)):
        lines.append(f"| [{path.relative_to(out)}]({path.relative_to(out)}) | {describe_file(path)} |")
    if (out / "performance.md").exists():
        lines.append("| [performance.md](performance.md) | speed figures from `python -m benchmarks` |")
    return "\n".join(lines) + "\n"


def describe_file(path: Path) -> str:
    name = path.stem
    descriptions = {
        "claims": "each claim of the paper: verdict, effect, its 95% interval and the design's detectable effect",
        "rl_training_curves": "RL reward against agent-steps, with and without kinematics (different rewards)",
        "rl_steps_to_target": "val minADE of RL checkpoints against agent-steps, with the common targets",
        "fig4_dl_vs_hybrid": "interactive val scenes: DL-only (left) and hybrid (right) predictions",
    }
    if name in descriptions:
        return descriptions[name] + (" (JSON)" if path.suffix == ".json" else "")
    if path.parent.name == "figures":
        return "bar chart with error bars over seeds (the paper's value as a diamond)"
    return "table: ours (mean ± std, n seeds) beside the paper's value"


@exit_on_user_error("hybrid.report")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("reports"))
    parser.add_argument("--results", type=Path, default=RESULTS_DIR, help="the compact results (default results/)")
    parser.add_argument("--tracking-uri", default=None, help="defaults to $MLFLOW_TRACKING_URI or sqlite:///mlflow.db")
    parser.add_argument("--metrics", metavar="TABLE", help="only write TABLE's cells as JSON (a DVC metrics file)")
    parser.add_argument("--metrics-out", type=Path, help="where --metrics writes its JSON")
    parser.add_argument("--profile", help="only runs of this profile (smoke, default, paper); default: the newest")
    parser.add_argument("--tables", help="comma-separated tables to report (default: every table in ablations/)")
    args = parser.parse_args(argv)
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # one bar per downloaded table otherwise
    uri = tracking_uri(args.tracking_uri)
    names = sorted(spec["name"] for spec in load_specs())
    only = args.tables.split(",") if args.tables else None
    for name in (only or []) + ([args.metrics] if args.metrics else []):
        if name not in names:
            parser.error(f"unknown table {name!r}; ablations/ defines {names}")
    if args.metrics:
        out = args.metrics_out or Path("metrics") / f"{args.metrics}.json"
        write_metrics(args.metrics, out, uri, args.profile)
        return
    command = "python -m hybrid.report" + (f" --profile {args.profile}" if args.profile else "")
    command += f" --tables {args.tables}" if args.tables else ""
    written = generate(args.out, uri, command, args.profile, args.results, only)
    print(f"wrote {len(written)} files into {args.out}/")


def write_metrics(name: str, path: Path, uri: str, profile: str | None = None) -> None:
    """One table's means and stds as a flat JSON: what `dvc metrics show` compares between runs."""
    spec = next(spec for spec in load_specs() if spec["name"] == name)
    table = TableData(spec, collect(open_client(uri), spec, profile))
    if not len(table.runs):
        raise MissingRuns(f"no finished runs for table {name!r} (profile {profile or 'any'}) in {uri}")
    by_cell: dict[str, float] = defaultdict(float)
    for row in sorted(set(table.runs["row"])):
        for column in sorted(spec["columns"]):
            cell = table.cell(row, f"val_{column}")
            if cell is not None:
                for stat in ("mean", "std", "n"):
                    by_cell[f"{row}.{column}.{stat}"] = round(getattr(cell, stat), 6)
    write_text(path, json.dumps(dict(by_cell), indent=2, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
