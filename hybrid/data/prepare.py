"""`python -m hybrid.data.prepare`: build the configured data's cache and its dataset card (DVC's data stage).

The card (card.json, card.md, scenes.png) is written into the cache folder, next to the shards it
describes; every run then logs it to MLflow. Split sizes and the card's headline numbers go to
`metrics/data.json` for `dvc metrics show`.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from pathlib import Path

import hydra
from omegaconf import DictConfig

from hybrid.config import register_configs, to_config
from hybrid.data.describe import CARD_FILES, write_card
from hybrid.data.sources import LoadedData, load_splits
from hybrid.errors import exit_on_user_error
from hybrid.runtime import configure_threads

register_configs()
log = logging.getLogger(__name__)


def ensure_card(loaded: LoadedData) -> dict:
    """The card of the training split, written once per cache.

    The card keeps every scene it describes, so a split beyond the cache's memory budget is described by its
    leading shards within the budget: a random sample, since the files are shuffled before they are sharded.
    """
    path = loaded.cache_dir / "card.json"
    if all((loaded.cache_dir / name).exists() for name in CARD_FILES):
        return json.loads(path.read_text())
    split = loaded.splits["train"] or loaded.splits["val"]
    scenes = split.leading_within_budget()
    if len(scenes) < len(split):
        log.info("dataset card: the first %d of %d scenes (the cache's memory budget)", len(scenes), len(split))
    return write_card(scenes, loaded.cache_dir)


def card_files(loaded: LoadedData) -> list[Path]:
    return [loaded.cache_dir / name for name in CARD_FILES if (loaded.cache_dir / name).exists()]


def data_metrics(loaded: LoadedData, card: dict) -> dict[str, float]:
    metrics = {f"num_{split}": float(len(scenes)) for split, scenes in loaded.splits.items()}
    metrics["skipped_files"] = float(len(loaded.skipped))
    overall = card.get("all", {})
    for key in ("interaction_fraction", "multimodal_share"):
        if isinstance(overall.get(key), int | float):
            metrics[key] = float(overall[key])
    return metrics


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
@exit_on_user_error("hybrid.data.prepare")
def main(cfg: DictConfig) -> None:
    config = to_config(cfg)
    configure_threads(config.num_threads)  # the one place the process's thread count is set
    loaded = load_splits(config.data)
    metrics = data_metrics(loaded, ensure_card(loaded))
    out = Path("metrics/data.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=out.parent, delete=False, suffix=".tmp") as handle:
        json.dump({"manifest_hash": loaded.manifest_hash, **metrics}, handle, indent=2, sort_keys=True)
    os.replace(handle.name, out)
    print(json.dumps(metrics, indent=2))


if __name__ == "__main__":
    main()
