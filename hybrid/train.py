"""`python -m hybrid.train`: the Hydra entry point. Validates the config, then runs the stage's rows."""

from __future__ import annotations

import logging
import os

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.table import Table

from hybrid.config import Config, register_configs, to_config
from hybrid.errors import exit_on_user_error
from hybrid.stages import Results, dl_output_dir, run_stage
from hybrid.tracking.callbacks import PARENT_RUN_ENV
from hybrid.tracking.runs import Tracker, lost_server, tracking_uri

log = logging.getLogger(__name__)
register_configs()

TABLE_COLUMNS = ("minADE", "minFDE", "MR", "brier_minFDE", "DAC", "collision_rate", "feasible_rate")


def print_results(results: Results, title: str) -> None:
    table = Table(title=title)
    table.add_column("row")
    for column in TABLE_COLUMNS:
        table.add_column(column, justify="right")
    for row, metrics in results.items():
        cells = [f"{metrics[f'val_{c}']:.3f}" if f"val_{c}" in metrics else "—" for c in TABLE_COLUMNS]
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


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
@exit_on_user_error("hybrid.train")
def main(cfg: DictConfig) -> None:
    config = to_config(cfg)  # bad values fail here, naming the key, before any work starts
    torch.set_num_threads(config.num_threads)
    if ddp_worker_rank() > 0:
        train_dl_as_ddp_worker(config)
        return
    uri = tracking_uri(config.tracking.uri)
    hydra_cfg = HydraConfig.get()
    tracker = Tracker(uri, config.tracking.experiment, os.environ.get(PARENT_RUN_ENV), hydra_cfg.job.name)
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


if __name__ == "__main__":
    main()
