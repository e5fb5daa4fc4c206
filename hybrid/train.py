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

from hybrid.config import register_configs, to_config
from hybrid.stages import Results, run_stage
from hybrid.tracking.callbacks import PARENT_RUN_ENV
from hybrid.tracking.runs import Tracker, tracking_uri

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


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    config = to_config(cfg)  # bad values fail here, naming the key, before any work starts
    torch.set_num_threads(config.num_threads)
    uri = tracking_uri(config.tracking.uri)
    hydra_cfg = HydraConfig.get()
    tracker = Tracker(uri, config.tracking.experiment, os.environ.get(PARENT_RUN_ENV), hydra_cfg.job.name)
    failed = True
    try:
        results = run_stage(config, OmegaConf.to_yaml(cfg), tracker)
        failed = False
    finally:
        tracker.close(failed=failed)
    print_results(
        results,
        f"{config.stage.name} · {config.data.name} · profile={config.profile_name} · seed={config.seed}",
    )


if __name__ == "__main__":
    main()
