"""A new variant of an ablation axis is one class plus one yaml: a toy one per axis (data source, heterogeneity
grouping, policy), registered here, composes from its yaml alone and runs at smoke scale (hybrid/core/registry.py)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from torch import nn

from hybrid.config import Config, register_configs, to_config
from hybrid.core.registry import Registry
from hybrid.core.validation import ConfigError
from hybrid.data.config import DataConfig
from hybrid.data.features import collate, featurise
from hybrid.data.scene import Scene
from hybrid.data.sources import SOURCES, GeneratedSource, load_prediction_scenes, load_splits
from hybrid.dl.local_encoder import GROUPINGS, Grouping
from hybrid.dl.module import TrajectoryModule
from hybrid.rl.policy import POLICIES, PolicyExtractor
from hybrid.rl.ppo import train_policy
from hybrid.rl.rollout import RLPredictor
from hybrid.rl.subscene import ground_truth_key_positions
from tests.dl.dl_scenes import make_scene
from tests.rl.scenes import NUM_FUTURE, road_scene

CONF = Path(__file__).resolve().parents[1] / "conf"
register_configs()


@SOURCES.register("toy_scenes")
class ToyScenes(GeneratedSource):
    """A tiny in-memory source: the DL tests' hand-built scenes, one per seed."""

    def generate(self, cfg: DataConfig, seed: int, count: int, progress: bool) -> list[Scene]:
        return [
            make_scene(seed + i, num_observed=cfg.num_observed, num_future=cfg.num_future, dt=cfg.dt)
            for i in range(count)
        ]


@GROUPINGS.register("near")
class Distances(Grouping):
    """Sources within 10 m of the centre agent, within 30 m, and farther."""

    num_classes = 3
    label = "near/mid/far"

    @staticmethod
    def classes(poses: torch.Tensor, num_agents: int) -> torch.Tensor:
        return torch.bucketize(poses[..., :2].norm(dim=-1), torch.tensor([10.0, 30.0], device=poses.device))


@POLICIES.register("toy_mean")
class MeanLanes(PolicyExtractor):
    """The motion state beside the mean of the valid lane nodes, through one linear layer."""

    table_name = "toy"
    config_keys = ("dim",)

    def __init__(self, observation_space: gym.spaces.Dict, dim: int = 64) -> None:
        super().__init__(observation_space, features_dim=dim)
        spaces = observation_space.spaces
        self.embed = nn.Linear(spaces["motion"].shape[-1] + spaces["lanes"].shape[-1], dim)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        lanes, mask = observations["lanes"], observations["lanes_mask"][..., None, None]
        mean = (lanes * mask).sum(dim=(1, 2)) / (mask.sum(dim=(1, 2)) * lanes.shape[2]).clamp(min=1.0)
        return torch.relu(self.embed(torch.cat([observations["motion"], mean], dim=-1)))


def compose_with(tmp_path: Path, yaml: dict[str, str], *overrides: str) -> Config:
    """The config tree plus the given option files (`group/name.yaml`: text) on Hydra's search path."""
    extra = tmp_path / "conf"
    for name, text in yaml.items():
        (extra / name).parent.mkdir(parents=True, exist_ok=True)
        (extra / name).write_text(text)
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return to_config(compose("config", overrides=[f"hydra.searchpath=[file://{extra}]", *overrides]))


def test_a_source_class_and_its_yaml_give_cached_splits(tmp_path: Path):
    cfg = compose_with(
        tmp_path,
        {"data/toy_scenes.yaml": "name: toy_scenes\n"},
        "data=toy_scenes",
        f"data.cache_dir={tmp_path / 'cache'}",
        "data.num_train=3",
        "data.num_val=2",
        "data.num_test=1",
    )
    loaded = load_splits(cfg.data, progress=False)
    assert {split: len(scenes) for split, scenes in loaded.splits.items()} == {"train": 3, "val": 2, "test": 1}
    assert all(scene.scene_id.startswith("test_") for split in loaded.splits.values() for scene in split)  # the toy's
    again = load_splits(cfg.data, progress=False)  # from the cache, under the same key
    assert again.manifest_hash == loaded.manifest_hash
    assert [s.scene_id for s in again.splits["val"]] == [s.scene_id for s in loaded.splits["val"]]
    with pytest.raises(ConfigError, match="prediction files are for data=av1 or data=av2"):
        load_prediction_scenes(cfg.data)


def test_a_grouping_class_and_its_row_yaml_give_a_heterogeneity_that_trains(tmp_path: Path):
    row = "# @package _global_\nrow_name: near_attr_dir_stack\nmodel:\n  attribute: near\n  stack: dir\n"
    cfg = compose_with(tmp_path, {"row/near_attr_dir_stack.yaml": row}, "row=near_attr_dir_stack", "stage=dl")
    assert (cfg.model.heterogeneity, cfg.row_name) == ("near_attr_dir_stack", "near_attr_dir_stack")
    torch.manual_seed(0)
    module = TrajectoryModule.from_configs(cfg.model, cfg.trainer)
    aggregate = module.model.local.layers[0].aggregate
    assert aggregate.key_weight.shape[:2] == (4, 2 * cfg.model.dim + Distances.num_classes)  # stacked per L/R/F/B
    batch = collate([(i, featurise(make_scene(i, num_agents=5))) for i in range(4)])
    optimizer = torch.optim.AdamW(module.parameters(), lr=1e-3)
    before = module.loss(batch, module(batch))["loss"]
    optimizer.zero_grad()
    before.backward()
    optimizer.step()
    after = module.loss(batch, module(batch))["loss"]
    assert torch.isfinite(before) and torch.isfinite(after) and after.item() != before.item()


def test_a_policy_class_and_its_yaml_train_with_ppo_and_roll_out(tmp_path: Path):
    cfg = compose_with(
        tmp_path,
        {"policy/toy_mean.yaml": "name: toy_mean\ndim: 16\n"},
        "policy=toy_mean",
        "profile=smoke",
        "rl.total_timesteps=128",
        "rl.n_steps=16",
        "rl.num_envs=8",
        "rl.batch_size=64",
        "rl.checkpoint_eval_every=0",
    )
    assert (cfg.policy.name, cfg.policy.dim) == ("toy_mean", 16)
    scenes = [road_scene()]
    path = train_policy(
        scenes, None, cfg.policy, cfg.env, cfg.reward, cfg.rl, seed=0, out_dir=tmp_path / "rl", progress=False
    )
    predictor = RLPredictor(path, cfg.policy, cfg.env, cfg.reward, cfg.rl)
    assert isinstance(predictor.policy.features_extractor, MeanLanes)
    keys = ground_truth_key_positions(scenes, cfg.rl.key_steps)
    prediction = predictor.predict(scenes, keys)
    assert prediction.trajectories.shape == (len(keys.agent_index), 1, NUM_FUTURE, 2)
    assert np.isfinite(prediction.trajectories).all()


def test_an_unknown_or_repeated_name_is_refused_naming_the_key():
    registry: Registry[int] = Registry("axis.name")
    registry.register("one")(1)
    assert registry["one"] == 1 and registry.names() == ("one",)
    with pytest.raises(ConfigError, match=r"'axis.name' = 'two' is not one of \['one'\]"):
        registry["two"]
    with pytest.raises(ValueError, match="registered twice"):
        registry.register("one")(2)
