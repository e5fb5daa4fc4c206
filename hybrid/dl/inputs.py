"""What the model reads, the same in training and prediction: scenes of the horizon it is built for, and
agent graphs of the radius and neighbour counts it was trained on."""

from __future__ import annotations

from typing import Any

from hybrid.core.validation import ConfigError
from hybrid.data.scene import Scene
from hybrid.dl.config import ModelConfig


def check_scenes(scenes: list[Scene], model_cfg: ModelConfig, split: str) -> None:
    """Every scene must match the horizon the model is built for; fail naming the scene and field."""
    if not scenes:
        raise ConfigError(f"config key 'data.num_{split}': the {split} split is empty, nothing to train or validate on")
    for scene in scenes:
        if scene.num_observed != model_cfg.num_observed:
            raise ConfigError(
                f"config key 'model.num_observed' = {model_cfg.num_observed}: {split} scene {scene.scene_id} "
                f"has num_observed {scene.num_observed}"
            )
        if scene.num_future != model_cfg.num_future:
            raise ConfigError(
                f"config key 'model.num_future' = {model_cfg.num_future}: {split} scene {scene.scene_id} "
                f"has num_future {scene.num_future}"
            )


def loader_kwargs(model_cfg: ModelConfig) -> dict[str, Any]:
    return {
        "local_radius": model_cfg.local_radius,
        "max_agent_neighbors": model_cfg.max_agent_neighbors,
        "max_lane_neighbors": model_cfg.max_lane_neighbors,
    }
