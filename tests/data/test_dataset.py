"""The DataLoader's order: global over a split that fits in memory, shard by shard over a larger one."""

from __future__ import annotations

from pathlib import Path

import torch
from torch.utils.data import RandomSampler

from hybrid.data.cache import read_cache, write_cache
from hybrid.data.dataset import ShardShuffleSampler, make_loader
from tests.data.test_cache import _scene


def test_shard_shuffle_visits_every_index_once_one_shard_at_a_time():
    ranges = [range(0, 4), range(4, 7), range(7, 12)]
    order = list(ShardShuffleSampler(ranges, torch.Generator().manual_seed(0)))
    assert sorted(order) == list(range(12)) and order != sorted(order)
    shard_of = [next(k for k, indices in enumerate(ranges) if index in indices) for index in order]
    runs = [shard for k, shard in enumerate(shard_of) if k == 0 or shard != shard_of[k - 1]]
    assert sorted(runs) == [0, 1, 2]  # each shard is one contiguous run


def test_loader_order_is_global_within_the_budget_and_shard_local_beyond(tmp_path: Path):
    scenes = [_scene(i, num_steps=12) for i in range(6)]
    manifest = write_cache(tmp_path, {"train": scenes}, "abc", shard_size=2)
    within = read_cache(tmp_path, "abc")["train"]
    loader = make_loader(within, batch_size=6, shuffle=True, num_workers=0, seed=3)
    assert isinstance(loader.sampler, RandomSampler)  # the order an in-memory list of scenes gets
    expected = torch.randperm(6, generator=torch.Generator().manual_seed(3)).tolist()
    assert list(loader.sampler) == expected

    beyond = read_cache(tmp_path, "abc", memory_budget=manifest.shards[0].size)["train"]
    loader = make_loader(beyond, batch_size=2, shuffle=True, num_workers=0, seed=3)
    assert isinstance(loader.sampler, ShardShuffleSampler)
    order = list(loader.sampler)
    assert sorted(order) == list(range(6)) and {frozenset(order[k : k + 2]) for k in (0, 2, 4)} == {
        frozenset({0, 1}),
        frozenset({2, 3}),
        frozenset({4, 5}),
    }


def _batches_in_this_process(scenes) -> int:
    loader = make_loader(scenes, batch_size=2, shuffle=False, num_workers=1, seed=0, cache_graphs=True)
    return sum(1 for _ in loader)


def test_loader_workers_start_inside_a_joblib_job():
    # a job of `hydra/launcher=joblib` runs in a loky process, whose default context cannot start them
    from joblib import Parallel, delayed

    scenes = [_scene(i, num_steps=12) for i in range(4)]
    counts = Parallel(n_jobs=2, backend="loky")(delayed(_batches_in_this_process)(scenes) for _ in range(2))
    assert counts == [2, 2]
