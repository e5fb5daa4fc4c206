"""Scenes → featurised items → padded batches, through a torch DataLoader.

A split read lazily from the cache (`SceneShards`) that is larger than its reader's memory budget is
shuffled shard by shard (`ShardShuffleSampler`), so each worker unpickles every shard once per epoch;
any other split is shuffled globally, as torch's `RandomSampler` does.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import torch
from torch.utils.data import DataLoader, Dataset, RandomSampler, Sampler, SequentialSampler

from hybrid.data.cache import SceneShards
from hybrid.data.features import SceneFeatures, collate, featurise
from hybrid.data.scene import Scene


class SceneDataset(Dataset):
    """Featurises scenes on access, so the work runs in the DataLoader workers."""

    def __init__(
        self,
        scenes: Sequence[Scene],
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


class ShardShuffleSampler(Sampler[int]):
    """Shards in a random order, the scenes of each shard in a random order.

    The files of an Argoverse split are shuffled before they are sharded, so each shard is already a random
    sample of the split; shuffling within shards then costs one shard read per shard per epoch.
    """

    def __init__(self, shard_ranges: Sequence[range], generator: torch.Generator) -> None:
        self.shard_ranges = list(shard_ranges)
        self.generator = generator

    def __len__(self) -> int:
        return sum(len(indices) for indices in self.shard_ranges)

    def __iter__(self) -> Iterator[int]:
        for shard in torch.randperm(len(self.shard_ranges), generator=self.generator).tolist():
            indices = self.shard_ranges[shard]
            yield from (indices.start + torch.randperm(len(indices), generator=self.generator)).tolist()


def make_loader(
    scenes: Sequence[Scene],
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
    if not shuffle:
        sampler: Sampler[int] = SequentialSampler(dataset)
    elif isinstance(scenes, SceneShards) and not scenes.fits_in_memory:
        sampler = ShardShuffleSampler(scenes.shard_ranges(), generator)
    else:
        sampler = RandomSampler(dataset, generator=generator)
    return DataLoader(
        dataset,
        batch_size=batch_size,
        sampler=sampler,
        num_workers=num_workers,
        collate_fn=collate,
        generator=generator,
        persistent_workers=num_workers > 0,
    )
