"""Scenes → featurised items → padded batches, through a torch DataLoader."""

from __future__ import annotations

import torch
from torch.utils.data import DataLoader, Dataset

from hybrid.data.features import SceneFeatures, collate, featurise
from hybrid.data.scene import Scene


class SceneDataset(Dataset):
    """Featurises scenes on access, so the work runs in the DataLoader workers."""

    def __init__(
        self,
        scenes: list[Scene],
        local_radius: float = 50.0,
        max_agent_neighbors: int = 32,
        max_lane_neighbors: int = 96,
    ) -> None:
        self.scenes = scenes
        self.local_radius = local_radius
        self.max_agent_neighbors = max_agent_neighbors
        self.max_lane_neighbors = max_lane_neighbors

    def __len__(self) -> int:
        return len(self.scenes)

    def __getitem__(self, index: int) -> tuple[int, SceneFeatures]:
        features = featurise(self.scenes[index], self.local_radius, self.max_agent_neighbors, self.max_lane_neighbors)
        return index, features


def make_loader(
    scenes: list[Scene],
    batch_size: int,
    shuffle: bool,
    num_workers: int,
    seed: int,
    *,
    local_radius: float = 50.0,
    max_agent_neighbors: int = 32,
    max_lane_neighbors: int = 96,
) -> DataLoader:
    """A DataLoader of `Batch`es; `seed` fixes the shuffling order independently of global state."""
    if not scenes:
        raise ValueError("make_loader needs at least one scene")
    dataset = SceneDataset(scenes, local_radius, max_agent_neighbors, max_lane_neighbors)
    generator = torch.Generator().manual_seed(seed)
    return DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=shuffle,
        num_workers=num_workers,
        collate_fn=collate,
        generator=generator,
        persistent_workers=num_workers > 0,
    )
