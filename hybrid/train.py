"""`python -m hybrid.train`: the Hydra entry point. Validates the config, then runs the stage's rows."""

from __future__ import annotations

import logging
import os

import hydra
from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.table import Table

from hybrid import ensemble_rows, imitation_rows
from hybrid.config import Config, register_configs, to_config
from hybrid.core.console import quiet_console
from hybrid.core.errors import exit_on_user_error
from hybrid.runtime import configure_threads
from hybrid.stages import Results, check_rows, dl_output_dir, run_stage
from hybrid.tracking.callbacks import PARENT_RUN_ENV
from hybrid.tracking.committed import ReusingTracker
from hybrid.tracking.results import RESULTS_DIR
from hybrid.tracking.runs import (
    HEADLINE_METRICS,
    Tracker,
    lost_server,
    recording_runs,
    run_name,
    tracking_uri,
    where_to_look,
)

log = logging.getLogger(__name__)
register_configs()


def print_results(results: Results, title: str) -> None:
    table = Table(title=title)
    table.add_column("row")
    for column in HEADLINE_METRICS:
        table.add_column(column, justify="right")
    for row, metrics in results.items():
        cells = [f"{metrics[f'val_{c}']:.3f}" if f"val_{c}" in metrics else "—" for c in HEADLINE_METRICS]
        table.add_row(row, *cells)
    Console(width=150).print(table)


def ddp_worker_rank() -> int:
    """Non-zero in a DDP worker that Lightning (or torchrun) started by re-running this same command."""
    return max(int(os.environ.get(name) or 0) for name in ("RANK", "NODE_RANK", "LOCAL_RANK"))


def train_dl_as_ddp_worker(config: Config) -> None:
    """A DDP worker joins the DL stage's training and nothing else: rank 0 alone tracks, evaluates and
    writes outputs, so a DDP run records one set of runs."""
    from hybrid.data.sources import load_splits
    from hybrid.dl.train import fit

    data = load_splits(config.data, progress=False)  # rank 0 built the cache before it launched this worker
    fit(
        data.splits["train"],
        data.splits["val"],
        config.model,
        config.trainer,
        seed=config.seed,
        out_dir=dl_output_dir(config),
        num_workers=config.data.num_workers,
        progress=False,
    )  # the same out_dir as StageRunner._dl_predictor: the ranks share checkpoints


def parent_tags(config: Config) -> dict[str, str]:
    """The tags of a single job's own parent run (a sweep's parent is tagged by its callback)."""
    tags = {"stage": config.stage.name, "profile": config.profile_name, "seed": str(config.seed)}
    if config.tracking.ablation is not None:
        tags["ablation"] = config.tracking.ablation
    return tags


def make_tracker(config: Config, uri: str) -> Tracker:
    """The job's tracker. A table's job (`tracking.ablation`) that skips finished rows also takes them from the
    committed results (`results/`, hybrid/tracking/committed.py), so a fresh clone computes only what changed."""
    args = (uri, config.tracking.experiment, os.environ.get(PARENT_RUN_ENV))
    kwargs = {"parent_name": run_name(f"{config.stage.name}-stage", config.seed), "parent_tags": parent_tags(config)}
    if config.tracking.skip_finished and config.tracking.ablation is not None:
        return ReusingTracker(*args, table=config.tracking.ablation, results_dir=RESULTS_DIR, **kwargs)
    return Tracker(*args, **kwargs)


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
@exit_on_user_error("hybrid.train")
def main(cfg: DictConfig) -> None:
    config = to_config(cfg)  # bad values fail here, naming the key, before any work starts
    imitation_rows.register_rows()
    ensemble_rows.register_rows()
    check_rows(config)
    quiet_console()
    configure_threads(config.num_threads)  # the one place the process's thread count is set
    if ddp_worker_rank() > 0:
        train_dl_as_ddp_worker(config)
        return
    uri = tracking_uri(config.tracking.uri)
    tracker = make_tracker(config, uri)
    try:
        results = run_stage(config, OmegaConf.to_yaml(cfg), tracker)
    except BaseException as error:
        tracker.fail(error)
        lost = lost_server(uri, error)
        if lost is not None:
            raise lost from error
        raise
    tracker.close()
    print_results(
        results,
        f"{config.stage.name} · {config.data.name} · profile={config.profile_name} · seed={config.seed}",
    )
    if tracker.owns_parent:  # a sweep's callback says where to look once, after its last job
        recordings = recording_runs(tracker.client, tracker.experiment_id, tracker.parent.run_id)
        print(where_to_look(uri, tracker.experiment, tracker.parent.run_id, recordings))


if __name__ == "__main__":
    main()
