"""Scenes → featurised items → padded batches, through a torch DataLoader.

With `cache_graphs`, every scene is featurised once before the first epoch (its local graph: the
neighbour indices and edge features, as HiVT's preprocessing stores them), in the loader's worker
processes, and each epoch only collates; without it (or when the features would not fit
`cache_budget_mib`) each scene is featurised on access, in the workers, every epoch. The two give
identical batches.

A split read lazily from the cache (`SceneShards`) that is larger than its reader's memory budget is
shuffled shard by shard (`ShardShuffleSampler`), so each worker unpickles every shard once per epoch;
any other split is shuffled globally, as torch's `RandomSampler` does.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
from collections.abc import Iterator, Sequence
from dataclasses import fields

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, RandomSampler, Sampler, SequentialSampler

from hybrid.data.cache import SceneShards
from hybrid.data.features import SceneFeatures, collate, featurise
from hybrid.data.scene import Scene


class SceneDataset(Dataset):
    """Featurises scenes on access, so the work runs in the DataLoader workers; or serves `features`,
    computed once beforehand (`featurise_all`)."""

    def __init__(
        self,
        scenes: Sequence[Scene],
        local_radius: float = 50.0,
        max_agent_neighbors: int = 32,
        max_lane_neighbors: int = 96,
        features: Sequence[SceneFeatures] | None = None,
    ) -> None:
        if features is not None and len(features) != len(scenes):
            raise ValueError(f"{len(features)} cached features for {len(scenes)} scenes")
        self.scenes = scenes
        self.local_radius = local_radius
        self.max_agent_neighbors = max_agent_neighbors
        self.max_lane_neighbors = max_lane_neighbors
        self.features = features

    def __len__(self) -> int:
        return len(self.scenes)

    def __getitem__(self, index: int) -> tuple[int, SceneFeatures]:
        if self.features is not None:
            return index, self.features[index]
        features = featurise(self.scenes[index], self.local_radius, self.max_agent_neighbors, self.max_lane_neighbors)
        return index, features


def _items(items: list[tuple[int, SceneFeatures]]) -> list[tuple[int, SceneFeatures]]:
    return items


def feature_bytes(features: SceneFeatures) -> int:
    return sum(
        getattr(features, f.name).nbytes for f in fields(features) if isinstance(getattr(features, f.name), np.ndarray)
    )


def worker_context(num_workers: int) -> multiprocessing.context.BaseContext | None:
    """The platform's own start method for loader workers. A job of Hydra's joblib launcher runs in a loky
    process, whose default context cannot start a DataLoader's workers."""
    return multiprocessing.get_context(multiprocessing.get_all_start_methods()[0]) if num_workers > 0 else None


def featurise_all(dataset: SceneDataset, num_workers: int) -> list[SceneFeatures]:
    """Every scene's features, computed once in `num_workers` processes (in order)."""
    loader = DataLoader(
        dataset,
        batch_size=32,
        num_workers=num_workers,
        collate_fn=_items,
        multiprocessing_context=worker_context(num_workers),
    )
    features: list[SceneFeatures] = []
    for items in loader:
        features.extend(f for _, f in items)
    return features


def fits_graph_cache(dataset: SceneDataset, budget_mib: float, probe: int = 16) -> bool:
    """Whether the whole split's features fit `budget_mib`, estimated from its first `probe` scenes; a split
    read lazily beyond its reader's memory budget never does (caching it would defeat that budget)."""
    scenes = dataset.scenes
    if isinstance(scenes, SceneShards) and not scenes.fits_in_memory:
        return False
    count = min(probe, len(scenes))
    sampled = sum(feature_bytes(dataset[i][1]) for i in range(count))
    return sampled / count * len(scenes) <= budget_mib * 2**20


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
    cache_graphs: bool = False,
    cache_budget_mib: float = 2048.0,
) -> DataLoader:
    """A DataLoader of `Batch`es; `seed` fixes the shuffling order independently of global state.

    `cache_graphs` featurises every scene once, up front, when the split's features fit `cache_budget_mib`.
    """
    if not scenes:
        raise ValueError("make_loader needs at least one scene")
    dataset = SceneDataset(scenes, local_radius, max_agent_neighbors, max_lane_neighbors)
    if cache_graphs and fits_graph_cache(dataset, cache_budget_mib):
        features = featurise_all(dataset, num_workers)
        dataset = SceneDataset(scenes, local_radius, max_agent_neighbors, max_lane_neighbors, features)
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
        multiprocessing_context=worker_context(num_workers),
    )
