"""The dataset card of a split beyond the cache's memory budget describes its leading shards within it."""

from __future__ import annotations

from pathlib import Path

from hybrid.data.cache import read_cache, write_cache
from hybrid.data.config import SyntheticConfig
from hybrid.data.describe import ensure_card
from hybrid.data.errors import SkipReport
from hybrid.data.sources import LoadedData
from hybrid.data.synthetic.generate import generate_scenes


def test_card_of_a_split_beyond_the_budget_describes_the_leading_shards(tmp_path: Path):
    scenes = generate_scenes(SyntheticConfig(max_agents=8), 20, 30, 0.1, seed=0, count=6)
    manifest = write_cache(tmp_path, {"train": scenes, "val": [], "test": []}, "abc", shard_size=2)
    budget = sum(shard.size for shard in manifest.shards[:2])
    splits = read_cache(tmp_path, "abc", memory_budget=budget)
    card = ensure_card(LoadedData(splits, "abc", SkipReport(), tmp_path))
    assert card["all"]["scenes"] == 4 and (tmp_path / "card.json").exists()
