"""`python -m hybrid.report`: the paper's tables, claims and figures, rebuilt from MLflow into `reports/`.

What a table holds (its rows, columns and the paper's numbers) lives in `ablations/*.yaml`; the runs
come from MLflow (`search_runs` by experiment and the `ablation` tag). Every file is written to a
temporary name and renamed, so a failed report never leaves a half-written file behind.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import tempfile
from collections import defaultdict
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import yaml
from mlflow.tracking import MlflowClient

from hybrid.errors import UserError, exit_on_user_error
from hybrid.tracking.runs import open_client, tracking_uri

ABLATIONS_DIR = Path(__file__).resolve().parents[1] / "ablations"
HIGHER_IS_BETTER = ("DAC", "feasible_rate", "goal_reach_rate")
REWARD_CURVE_KEY = "rl/episode_reward"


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
    cells: dict[str, dict[str, Cell]] = field(default_factory=dict)  # row → column → Cell
    run_ids: dict[str, list[str]] = field(default_factory=dict)  # row → run ids (one per seed)
    last_update: int = 0  # ms since epoch of the newest run used
    profiles: set[str] = field(default_factory=set)  # the `profile` tags of the runs used

    @property
    def row_keys(self) -> list[str]:
        if self.spec.get("rows_from_runs"):
            return sorted(self.cells)
        return [row["key"] for row in self.spec["rows"]]

    def label(self, row: str) -> str:
        for spec_row in self.spec.get("rows", []):
            if spec_row["key"] == row:
                return spec_row["label"]
        return row

    def paper(self, row: str, column: str) -> float | None:
        for spec_row in self.spec.get("rows", []):
            if spec_row["key"] == row:
                return spec_row.get("paper", {}).get(column)
        return None


def load_specs(directory: Path = ABLATIONS_DIR) -> list[dict]:
    return [yaml.safe_load(path.read_text()) for path in sorted(directory.glob("*.yaml"))]


def collect(client: MlflowClient, spec: dict, profile: str | None = None) -> TableData:
    """The newest finished run of each (row, seed) of the table's ablation (of one `profile`, if given)."""
    table = TableData(spec)
    experiment = client.get_experiment_by_name(spec["experiment"])
    if experiment is None:
        return table
    runs = client.search_runs(
        [experiment.experiment_id],
        filter_string=f"tags.ablation = '{spec['name']}' and attributes.status = 'FINISHED'"
        + (f" and tags.profile = '{profile}'" if profile else ""),
        max_results=50_000,
        order_by=["attributes.start_time DESC"],
    )
    newest: dict[tuple[str, str], object] = {}
    for run in runs:
        key = (run.data.tags.get("row", "?"), run.data.tags.get("seed", "?"))
        if key not in newest and any(k.startswith("val_") for k in run.data.metrics):
            newest[key] = run
    by_row: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (row, _seed), run in sorted(newest.items()):
        for column in spec["columns"]:
            value = run.data.metrics.get(f"val_{column}")
            if value is not None:
                by_row[row][column].append(value)
        table.run_ids.setdefault(row, []).append(run.info.run_id)
        table.last_update = max(table.last_update, run.info.end_time or run.info.start_time)
        table.profiles.add(run.data.tags.get("profile", "?"))
    table.cells = {row: {c: Cell(v) for c, v in columns.items()} for row, columns in by_row.items()}
    return table


def format_cell(cell: Cell | None, row_has_runs: bool = False) -> str:
    if cell is None:
        return "—" if row_has_runs else "missing"
    spread = f" ± {cell.std:.3f}" if cell.n > 1 else ""
    return f"{cell.mean:.3f}{spread} (n={cell.n})"


def markdown_table(table: TableData) -> str:
    spec = table.spec
    header = ["row"]
    for column in spec["columns"]:
        header.append(f"{column} (ours)")
        if any(table.paper(r, column) is not None for r in table.row_keys):
            header += [f"{column} (paper)", "Δ"]
    lines = [f"# {spec['title']}", "", f"Command: `{spec['command']}`", ""]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in table.row_keys:
        cells = [table.label(row)]
        for column in spec["columns"]:
            ours = table.cells.get(row, {}).get(column)
            cells.append(format_cell(ours, row in table.run_ids))
            if any(table.paper(r, column) is not None for r in table.row_keys):
                paper = table.paper(row, column)
                cells.append("—" if paper is None else f"{paper:.3f}")
                cells.append("—" if paper is None or ours is None else f"{ours.mean - paper:+.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Cells are mean ± sample std over seeds (n = number of seeds); `missing` means no finished run, "
        "— a metric the row does not log.",
    ]
    return "\n".join(lines) + "\n"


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
            ours = table.cells.get(row, {}).get(column)
            paper = table.paper(row, column)
            if ours is None:
                text = "--" if row in table.run_ids else "missing"
            else:
                text = f"{ours.mean:.3f}$\\pm${ours.std:.3f}"
            if paper is not None:
                text += f" ({paper:.3f})"
            cells.append(text)
        label = table.label(row).replace("_", "\\_").replace("|", "/")
        lines.append(f"{label} & " + " & ".join(cells) + " \\\\")
    lines += [
        "\\hline",
        "\\end{tabular}",
        "\\end{center}",
        f"\\caption{{{spec['title']}. Ours: mean$\\pm$std over seeds; the paper's value in parentheses.}}",
        "\\end{table}",
    ]
    return "\n".join(lines) + "\n"


# ---- claims -----------------------------------------------------------------------------------
@dataclass
class Verdict:
    claim: str
    verdict: str
    rule: str
    evidence: str


def compare(table: TableData, better: str, worse: str, column: str) -> tuple[str, str]:
    """'replicated' when `better` wins by more than the larger seed spread (needs ≥ 2 seeds each),
    'not replicated' when it loses by more than that, 'inconclusive' otherwise."""
    a = table.cells.get(better, {}).get(column)
    b = table.cells.get(worse, {}).get(column)
    if a is None or b is None:
        return "inconclusive", f"{column}: {better} or {worse} missing"
    return compare_cells(a, b, column, f"{column}: {better}", worse)


def compare_cells(a: Cell, b: Cell, column: str, label_a: str, label_b: str) -> tuple[str, str]:
    """The rule of `compare` on two cells of `column` (lower is better unless HIGHER_IS_BETTER)."""
    sign = 1.0 if column in HIGHER_IS_BETTER else -1.0
    gain = sign * (a.mean - b.mean)
    spread = max(a.std, b.std)
    evidence = f"{label_a} {a.mean:.3f}±{a.std:.3f} vs {label_b} {b.mean:.3f}±{b.std:.3f} (n={a.n},{b.n})"
    if min(a.n, b.n) < 2:
        return "inconclusive", evidence + "; fewer than 2 seeds"
    if gain > spread:
        return "replicated", evidence
    if -gain > spread:
        return "not replicated", evidence
    return "inconclusive", evidence


def combine(verdicts: list[str]) -> str:
    if all(v == "replicated" for v in verdicts):
        return "replicated"
    if any(v == "not replicated" for v in verdicts):
        return "not replicated"
    return "inconclusive"


def claims(tables: dict[str, TableData], curves: dict[str, list[np.ndarray]]) -> list[Verdict]:
    rule = "a difference in means larger than the larger sample std over seeds (≥ 2 seeds each)"
    out = []
    dl = tables.get("dl_table")
    if dl is not None:
        order = ["none", "type_attr", "dir_attr_type_stack", "type_attr_dir_stack"]
        pairs = [compare(dl, better, worse, "minFDE") for worse, better in itertools.pairwise(order)]
        out.append(
            Verdict(
                "DL: heterogeneity ordering none > type_attr > dir_attr_type_stack > type_attr_dir_stack (minFDE)",
                combine([p[0] for p in pairs]),
                "each consecutive pair: " + rule,
                "; ".join(p[1] for p in pairs),
            )
        )
    rl = tables.get("rl_table")
    if rl is not None:
        pairs = [
            compare(rl, "transformer", "vanilla", "minADE"),
            compare(rl, "transformer_kin", "vanilla_kin", "minADE"),
        ]
        out.append(
            Verdict(
                "RL: Transformer PPO beats vanilla (MLP) PPO",
                combine([p[0] for p in pairs]),
                "with and without kinematics: " + rule,
                "; ".join(p[1] for p in pairs),
            )
        )
        pairs = [
            compare(rl, "vanilla_kin", "vanilla", "minADE"),
            compare(rl, "transformer_kin", "transformer", "minADE"),
        ]
        out.append(
            Verdict(
                "RL: the kinematic model improves accuracy",
                combine([p[0] for p in pairs]),
                "both policies: " + rule,
                "; ".join(p[1] for p in pairs),
            )
        )
        out.append(training_speed_claim(curves))
        out.append(generalisation_claim(rl))
        out.append(learning_check(rl))
    main = tables.get("main_table")
    if main is not None:
        pairs = [compare(main, "hybrid", "dl", "DAC"), compare(main, "hybrid", "dl", "collision_rate")]
        out.append(
            Verdict(
                "Hybrid improves DAC and scene compatibility (collision rate) over DL-only",
                combine([p[0] for p in pairs]),
                rule,
                "; ".join(p[1] for p in pairs),
            )
        )
    return out


def normalised_area(curve: np.ndarray) -> float:
    """Mean of the reward curve over the training steps: higher means the reward rose sooner."""
    return float(np.mean(curve[:, 1])) if len(curve) else math.nan


def training_speed_claim(curves: dict[str, list[np.ndarray]]) -> Verdict:
    rule = (
        "mean episode reward over training (area under the curve) higher with kinematics, by more than the seed spread"
    )
    evidence, verdicts = [], []
    for policy in ("vanilla", "transformer"):
        kin = [normalised_area(c) for c in curves.get(f"{policy}_kin", [])]
        free = [normalised_area(c) for c in curves.get(policy, [])]
        if len(kin) < 2 or len(free) < 2:
            verdicts.append("inconclusive")
            evidence.append(f"{policy}: curves for fewer than 2 seeds")
            continue
        gain = np.mean(kin) - np.mean(free)
        spread = max(np.std(kin, ddof=1), np.std(free, ddof=1))
        verdicts.append("replicated" if gain > spread else "not replicated" if -gain > spread else "inconclusive")
        evidence.append(f"{policy}: AUC {np.mean(kin):.3f} (kin) vs {np.mean(free):.3f} (point mass)")
    return Verdict("RL: the kinematic model speeds up training", combine(verdicts), rule, "; ".join(evidence))


def generalisation_claim(rl: TableData) -> Verdict:
    """Trained on a fraction of the training scenes, the policy must beat the non-learned spline on val."""
    verdict, evidence = compare(rl, "transformer_kin", "spline", "minADE")
    return Verdict(
        "RL: trained on a small fraction of the training set, the policy generalises to val",
        verdict,
        "the paper's row beats the cubic spline through the same val key positions on minADE, beyond the seed spread",
        evidence,
    )


def learning_check(rl: TableData) -> Verdict:
    """Not a claim of the paper, the precondition of all of them: training must improve on the policy's own
    initialisation (`untrained_minADE`, the same rollouts with the untrained weights; ≈ holding speed and steering)."""
    verdicts, evidence = [], []
    for row in ("vanilla", "vanilla_kin", "transformer", "transformer_kin"):
        trained = rl.cells.get(row, {}).get("minADE")
        initial = rl.cells.get(row, {}).get("untrained_minADE")
        if trained is None or initial is None:
            verdicts.append("inconclusive")
            evidence.append(f"{row}: missing")
            continue
        verdict, text = compare_cells(trained, initial, "minADE", f"{row}: trained", "untrained")
        verdicts.append(verdict)
        evidence.append(text)
    return Verdict(
        "RL (our check): every trained policy beats its own untrained initialisation",
        combine(verdicts),
        "val minADE, each Table 3 row, trained vs untrained: a difference in means larger than the larger seed std",
        "; ".join(evidence),
    )


# ---- figures ----------------------------------------------------------------------------------
def bar_chart(table: TableData, column: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in table.row_keys if column in table.cells.get(r, {})]
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * max(len(rows), 1), 3.4))
    means = [table.cells[r][column].mean for r in rows]
    stds = [table.cells[r][column].std for r in rows]
    ax.bar(range(len(rows)), means, yerr=stds, capsize=4, color="#4c72b0", label="ours (mean ± std)")
    papers = [table.paper(r, column) for r in rows]
    if any(p is not None for p in papers):
        xs = [i for i, p in enumerate(papers) if p is not None]
        ax.scatter(xs, [papers[i] for i in xs], color="#dd8452", zorder=3, marker="D", label="paper")
    ax.set_xticks(range(len(rows)), rows, rotation=25, ha="right", fontsize=8)
    ax.set_ylabel(column)
    ax.set_title(f"{table.spec['name']}: {column}", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def curve_figure(curves: dict[str, list[np.ndarray]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    colors = {
        "vanilla": "#4c72b0",
        "vanilla_kin": "#55a868",
        "transformer": "#c44e52",
        "transformer_kin": "#8172b2",
    }
    for row, row_curves in sorted(curves.items()):
        for i, curve in enumerate(row_curves):
            ax.plot(
                curve[:, 0],
                curve[:, 1],
                color=colors.get(row, "grey"),
                alpha=0.8,
                linestyle="-" if row.endswith("_kin") else "--",
                label=row if i == 0 else None,
            )
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean episode reward")
    ax.set_title("RL training curves: solid with kinematics, dashed point mass", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def save_figure(fig, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120, metadata={"Software": None})
    os.replace(tmp, path)


def reward_curves(client: MlflowClient, rl: TableData) -> dict[str, list[np.ndarray]]:
    curves: dict[str, list[np.ndarray]] = {}
    for row, run_ids in sorted(rl.run_ids.items()):
        if row == "spline":
            continue
        for run_id in run_ids:
            history = client.get_metric_history(run_id, REWARD_CURVE_KEY)
            if history:
                points = sorted((m.step, m.value) for m in history)
                curves.setdefault(row, []).append(np.array(points, dtype=float))
    return curves


# ---- writing ------------------------------------------------------------------------------------
def write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False, suffix=".tmp") as handle:
        handle.write(text)
    os.replace(handle.name, path)


def claims_markdown(verdicts: list[Verdict]) -> str:
    lines = ["# The paper's claims, tested", "", "| claim | verdict | rule | evidence |", "|---|---|---|---|"]
    lines += [f"| {v.claim} | **{v.verdict}** | {v.rule} | {v.evidence} |" for v in verdicts]
    return "\n".join(lines) + "\n"


def download_panel(client: MlflowClient, tables: dict[str, TableData], out: Path) -> str | None:
    """The Figure-4-style panel is drawn by the hybrid stage; take the newest one logged in the main table."""
    main = tables.get("main_table")
    if main is None:
        return None
    for run_id in sorted(main.run_ids.get("hybrid", []), reverse=True):
        names = [a.path for a in client.list_artifacts(run_id, "figures")]
        if "figures/fig4_dl_vs_hybrid.png" in names:
            with tempfile.TemporaryDirectory() as tmp:
                local = client.download_artifacts(run_id, "figures/fig4_dl_vs_hybrid.png", tmp)
                target = out / "figures" / "fig4_dl_vs_hybrid.png"
                os.replace(local, target)
            return target.name
    return None


def generate(out: Path, uri: str, command: str, profile: str | None = None) -> list[Path]:
    client = open_client(uri)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    tables = {spec["name"]: collect(client, spec, profile) for spec in load_specs()}
    written: list[Path] = []
    for table in tables.values():
        base = out / table.spec["report"]
        write_text(base.with_suffix(".md"), markdown_table(table))
        write_text(base.with_suffix(".tex"), latex_table(table))
        written += [base.with_suffix(".md"), base.with_suffix(".tex")]
        for column in table.spec["columns"][:2]:
            if any(column in cells for cells in table.cells.values()):
                figure = out / "figures" / f"{table.spec['report']}_{column}.png"
                bar_chart(table, column, figure)
                written.append(figure)
    curves = reward_curves(client, tables["rl_table"]) if "rl_table" in tables else {}
    if curves:
        curve_figure(curves, out / "figures" / "rl_training_curves.png")
        written.append(out / "figures" / "rl_training_curves.png")
    write_text(out / "claims.md", claims_markdown(claims(tables, curves)))
    written.append(out / "claims.md")
    panel = download_panel(client, tables, out)
    if panel:
        written.append(out / "figures" / panel)
    write_text(out / "README.md", index_markdown(tables, written, out, command))
    return written


def index_markdown(tables: dict[str, TableData], written: list[Path], out: Path, command: str) -> str:
    from hybrid.tracking.runs import git_state

    newest = max((t.last_update for t in tables.values()), default=0)
    profiles = set().union(*(t.profiles for t in tables.values()))
    date = datetime.fromtimestamp(newest / 1000, tz=timezone.utc).strftime("%Y-%m-%d") if newest else "no runs"
    lines = [
        "# reports/",
        "",
        "Generated by `hybrid.report` from the MLflow store; do not edit by hand.",
        "",
        f"- command: `{command}`",
        f"- git commit: `{git_state()['git_commit']}`",
        f"- date of the newest run used: {date}",
        f"- profile of the runs used: {', '.join(sorted(profiles)) or 'none'}",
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
    if name == "claims":
        return "each claim of the paper with its verdict and the rule that decides it"
    if name == "rl_training_curves":
        return "RL reward against steps, with and without kinematics"
    if name == "fig4_dl_vs_hybrid":
        return "interactive val scenes: DL-only (left) and hybrid (right) predictions"
    if path.parent.name == "figures":
        return "bar chart with error bars over seeds (paper's value as a diamond)"
    return "table: ours (mean ± std, n seeds) beside the paper's value and the difference"


class MissingRuns(UserError):
    """The store holds no finished run for what was asked."""

    exit_code = 6
    hint = "run the table's sweep first (see the README's command table), or pass the --tracking-uri that holds it"


@exit_on_user_error("hybrid.report")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("reports"))
    parser.add_argument("--tracking-uri", default=None, help="defaults to $MLFLOW_TRACKING_URI or sqlite:///mlflow.db")
    parser.add_argument("--metrics", metavar="TABLE", help="only write TABLE's cells as JSON (a DVC metrics file)")
    parser.add_argument("--metrics-out", type=Path, help="where --metrics writes its JSON")
    parser.add_argument("--profile", help="only runs of this profile (smoke, default, paper); default: any")
    args = parser.parse_args(argv)
    uri = tracking_uri(args.tracking_uri)
    if args.metrics:
        tables = sorted(spec["name"] for spec in load_specs())
        if args.metrics not in tables:
            parser.error(f"--metrics: unknown table {args.metrics!r}; ablations/ defines {tables}")
        out = args.metrics_out or Path("metrics") / f"{args.metrics}.json"
        write_metrics(args.metrics, out, uri, args.profile)
        return
    command = "python -m hybrid.report" + (f" --profile {args.profile}" if args.profile else "")
    written = generate(args.out, uri, command, args.profile)
    print(f"wrote {len(written)} files into {args.out}/")


def write_metrics(name: str, path: Path, uri: str, profile: str | None = None) -> None:
    """One table's means and stds as a flat JSON: what `dvc metrics show` compares between runs."""
    spec = next(spec for spec in load_specs() if spec["name"] == name)
    table = collect(open_client(uri), spec, profile)
    if not table.cells:
        raise MissingRuns(f"no finished runs for table {name!r} (profile {profile or 'any'}) in {uri}")
    flat = {
        f"{row}.{column}.{stat}": round(getattr(cell, stat), 6)
        for row, columns in sorted(table.cells.items())
        for column, cell in sorted(columns.items())
        for stat in ("mean", "std", "n")
    }
    write_text(path, json.dumps(flat, indent=2, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
