"""`python -m hybrid.data.prepare`: build the configured data's cache and its dataset card (DVC's data stage).

The card (card.json, card.md, scenes.png) is written into the cache folder, next to the shards it
describes; every run then logs it to MLflow. Split sizes and the card's headline numbers go to
`metrics/data.json` for `dvc metrics show`.
"""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from omegaconf import DictConfig

from hybrid.config import register_configs, to_config
from hybrid.core.errors import exit_on_user_error
from hybrid.core.files import atomic_write
from hybrid.data.describe import ensure_card
from hybrid.data.sources import LoadedData, load_splits
from hybrid.runtime import configure_threads

register_configs()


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
    atomic_write(out, json.dumps({"manifest_hash": loaded.manifest_hash, **metrics}, indent=2, sort_keys=True).encode())
    print(json.dumps(metrics, indent=2))


if __name__ == "__main__":
    main()
