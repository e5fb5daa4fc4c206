"""Sharded on-disk cache of parsed or generated scenes, keyed by a hash of the data config.

Layout of a cache directory: `<split>-<index>.pkl` shards of up to `SHARD_SIZE` scenes and
`SHARD_BYTES` pickled bytes (pickle protocol 5) and `manifest.json`, written last. Every file is
written to a temp file and moved into place with `os.replace`, and the manifest records each
shard's size and sha256, so a cache that a crash left half-written is detected on read and
rebuilt instead of half-loaded.

Memory is bounded by the shard size, not the dataset size, both ways: `CacheWriter` writes each
shard as soon as it is full, and a split is read back as `SceneShards`, which unpickles a shard
on first access and keeps at most `MEMORY_BUDGET` bytes of shards (least recently used first out).
"""

from __future__ import annotations

import bisect
import dataclasses
import hashlib
import itertools
import json
import logging
import pickle
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path

from hybrid import __version__
from hybrid.core.files import atomic_write
from hybrid.data.scene import Scene

CACHE_FORMAT_VERSION = 1  # bump when the shard layout changes (the Scene model is in the code hash)
SHARD_SIZE = 1000  # scenes per shard at most
# pickled bytes per shard at most: an AV2 scene with its map is ~180 kB (~360 a shard), a synthetic one ~50 kB
SHARD_BYTES = 64 * 2**20
# pickled bytes of shards one reader keeps unpickled; a split within it is shuffled globally (see dataset.py)
MEMORY_BUDGET = 512 * 2**20
MANIFEST_NAME = "manifest.json"
HASH_BLOCK = 2**20  # bytes read at a time when checking a shard's sha256

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Shard:
    name: str
    split: str
    count: int
    size: int  # bytes
    sha256: str


@dataclasses.dataclass(frozen=True)
class Manifest:
    config_hash: str
    counts: dict[str, int]
    shards: list[Shard]
    extra: dict  # whatever the writer wants back (e.g. the skip report of the parse)
    created: str  # ISO time, UTC
    code_version: str
    format_version: int = CACHE_FORMAT_VERSION

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2, sort_keys=True)

    @staticmethod
    def from_json(text: str) -> Manifest:
        data = json.loads(text)
        data["shards"] = [Shard(**shard) for shard in data["shards"]]
        return Manifest(**data)


class CacheWriter:
    """Writes scenes shard by shard as they arrive, so building a cache holds one shard per split, not the splits.

    `finish` writes the manifest; until then the directory has none and reads as half-written.
    """

    def __init__(
        self,
        directory: str | Path,
        config_hash: str,
        splits: Iterable[str],
        shard_size: int = SHARD_SIZE,
        shard_bytes: int = SHARD_BYTES,
    ) -> None:
        self.directory = Path(directory)
        self.config_hash = config_hash
        self.shard_size = shard_size
        self.shard_bytes = shard_bytes
        self.directory.mkdir(parents=True, exist_ok=True)
        # an old manifest would vouch for shards that are about to be replaced
        (self.directory / MANIFEST_NAME).unlink(missing_ok=True)
        self.counts = {split: 0 for split in splits}
        self.shards: list[Shard] = []
        self._pending: dict[str, list[Scene]] = {split: [] for split in self.counts}
        self._pending_bytes = dict.fromkeys(self.counts, 0)
        self._next_index = dict.fromkeys(self.counts, 0)

    def add(self, split: str, scene: Scene) -> None:
        """Append one scene to `split`; a shard that reaches its size or byte limit is written at once."""
        self._pending[split].append(scene)
        self._pending_bytes[split] += len(pickle.dumps(scene, protocol=5))
        self.counts[split] += 1
        if len(self._pending[split]) >= self.shard_size or self._pending_bytes[split] >= self.shard_bytes:
            self._flush(split)

    def _flush(self, split: str) -> None:
        chunk = self._pending[split]
        if not chunk:
            return
        data = pickle.dumps(chunk, protocol=5)
        name = f"{split}-{self._next_index[split]:05d}.pkl"
        atomic_write(self.directory / name, data)
        self.shards.append(Shard(name, split, len(chunk), len(data), hashlib.sha256(data).hexdigest()))
        self._next_index[split] += 1
        self._pending[split], self._pending_bytes[split] = [], 0

    def finish(self, extra: dict | None = None) -> Manifest:
        """Write the last shards and then the manifest, and remove shards of an earlier cache; returns the manifest."""
        for split in self.counts:
            self._flush(split)
        manifest = Manifest(
            config_hash=self.config_hash,
            counts=dict(self.counts),
            shards=list(self.shards),
            extra=dict(extra or {}),
            created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
            code_version=__version__,
        )
        atomic_write(self.directory / MANIFEST_NAME, manifest.to_json().encode())
        current = {shard.name for shard in self.shards}
        for stale in self.directory.glob("*.pkl"):
            if stale.name not in current:
                stale.unlink(missing_ok=True)
        return manifest


def write_cache(
    directory: str | Path,
    splits: Mapping[str, Iterable[Scene]],
    config_hash: str,
    extra: dict | None = None,
    shard_size: int = SHARD_SIZE,
) -> Manifest:
    """Write the splits as shards, then the manifest; returns the manifest."""
    writer = CacheWriter(directory, config_hash, splits, shard_size)
    for split, scenes in splits.items():
        for scene in scenes:
            writer.add(split, scene)
    return writer.finish(extra)


class CacheError(RuntimeError):
    """A shard that passed its checks when the cache was opened cannot be read back now."""


class SceneShards(Sequence[Scene]):
    """One split of a cache as a read-only sequence that unpickles its shards on first access.

    At most `memory_budget` pickled bytes of shards stay unpickled (least recently used evicted first,
    the shard in use always kept), so iterating a split of any size holds about that much. The cache is
    not copied when the sequence is pickled (e.g. into DataLoader workers): each copy reads on its own.
    """

    def __init__(self, directory: str | Path, shards: Sequence[Shard], memory_budget: int = MEMORY_BUDGET) -> None:
        self.directory = Path(directory)
        self.shards = list(shards)
        self.memory_budget = memory_budget
        self.starts = [0, *itertools.accumulate(shard.count for shard in self.shards)]
        self._loaded: OrderedDict[int, list[Scene]] = OrderedDict()

    def __len__(self) -> int:
        return self.starts[-1]

    @property
    def nbytes(self) -> int:
        """Pickled bytes of the whole split."""
        return sum(shard.size for shard in self.shards)

    @property
    def fits_in_memory(self) -> bool:
        """Whether every shard of the split stays loaded at once."""
        return self.nbytes <= self.memory_budget

    def leading_within_budget(self) -> SceneShards:
        """The first shards whose sizes add up to at most the memory budget (at least one shard), so a pass that
        keeps every scene it sees (e.g. the dataset card) stays within the budget; the whole split when it fits."""
        sizes = itertools.accumulate(shard.size for shard in self.shards)
        count = max(1, sum(1 for total in sizes if total <= self.memory_budget))
        return SceneShards(self.directory, self.shards[:count], self.memory_budget)

    def shard_ranges(self) -> list[range]:
        """The indices each shard holds, in order."""
        return [range(start, stop) for start, stop in itertools.pairwise(self.starts)]

    def __getitem__(self, index: int | slice) -> Scene | list[Scene]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"scene index {index} out of range for {len(self)} scenes")
        shard = bisect.bisect_right(self.starts, index) - 1
        return self._shard(shard)[index - self.starts[shard]]

    def __iter__(self) -> Iterator[Scene]:
        for shard in range(len(self.shards)):
            yield from self._shard(shard)

    def _shard(self, shard: int) -> list[Scene]:
        if shard in self._loaded:
            self._loaded.move_to_end(shard)
            return self._loaded[shard]
        scenes = self._read(self.shards[shard])
        self._loaded[shard] = scenes
        loaded_bytes = sum(self.shards[k].size for k in self._loaded)
        while len(self._loaded) > 1 and loaded_bytes > self.memory_budget:
            evicted, _ = self._loaded.popitem(last=False)
            loaded_bytes -= self.shards[evicted].size
        return scenes

    def _read(self, shard: Shard) -> list[Scene]:
        path = self.directory / shard.name
        data = path.read_bytes() if path.exists() else None
        problem = _shard_problem(data, shard)
        if problem:
            raise CacheError(f"scene cache shard {path} {problem} (changed after the cache was opened)")
        try:
            scenes = pickle.loads(data)
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, KeyError) as error:
            raise CacheError(f"scene cache shard {path} cannot be unpickled ({error})") from None
        if not isinstance(scenes, list) or len(scenes) != shard.count:
            raise CacheError(f"scene cache shard {path} does not hold the {shard.count} scenes its manifest lists")
        return scenes

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_loaded": OrderedDict()}


def read_manifest(directory: str | Path) -> Manifest | None:
    """The manifest of a cache directory, or None (with a logged reason) when it is unusable."""
    directory = Path(directory)
    path = directory / MANIFEST_NAME
    if not directory.exists():
        log.info("no scene cache at %s: building it", directory)
        return None
    if not path.exists():
        log.warning("scene cache %s has no manifest (half-written?): rebuilding it", directory)
        return None
    try:
        manifest = Manifest.from_json(path.read_text())
    except (ValueError, TypeError, KeyError) as error:
        log.warning("scene cache manifest %s is corrupt (%s): rebuilding it", path, error)
        return None
    if manifest.format_version != CACHE_FORMAT_VERSION:
        log.warning(
            "scene cache %s has format %s, this code writes %s: rebuilding it",
            directory,
            manifest.format_version,
            CACHE_FORMAT_VERSION,
        )
        return None
    return manifest


def read_cache(
    directory: str | Path, config_hash: str, memory_budget: int = MEMORY_BUDGET
) -> dict[str, SceneShards] | None:
    """The cached splits, read lazily, or None (with a logged reason) when absent, stale or damaged.

    Every shard is checked against its size and sha256 here, reading it in blocks, so a damaged cache
    is rebuilt before any scene is used while memory stays at one block.
    """
    directory = Path(directory)
    manifest = read_manifest(directory)
    if manifest is None:
        return None
    if manifest.config_hash != config_hash:
        log.warning(
            "scene cache %s was built for config %s, not %s: rebuilding it",
            directory,
            manifest.config_hash[:12],
            config_hash[:12],
        )
        return None
    shards: dict[str, list[Shard]] = {split: [] for split in manifest.counts}
    for shard in manifest.shards:
        if shard.split not in shards:
            log.warning("scene cache shard %s names split %r, not in the manifest: rebuilding", shard.name, shard.split)
            return None
        path = directory / shard.name
        problem = _file_problem(path, shard)
        if problem:
            log.warning("scene cache shard %s %s: rebuilding the cache", path, problem)
            return None
        shards[shard.split].append(shard)
    listed = {split: sum(shard.count for shard in split_shards) for split, split_shards in shards.items()}
    if listed != manifest.counts:
        log.warning(
            "scene cache %s lists %s scenes in its shards, manifest says %s: rebuilding it",
            directory,
            listed,
            manifest.counts,
        )
        return None
    return {split: SceneShards(directory, split_shards, memory_budget) for split, split_shards in shards.items()}


def _file_problem(path: Path, shard: Shard) -> str:
    if not path.exists():
        return "is missing"
    size = path.stat().st_size
    if size != shard.size:
        return f"has {size} bytes, manifest says {shard.size}"
    digest = hashlib.sha256()
    with path.open("rb") as file:
        while block := file.read(HASH_BLOCK):
            digest.update(block)
    if digest.hexdigest() != shard.sha256:
        return "does not match its sha256"
    return ""


def _shard_problem(data: bytes | None, shard: Shard) -> str:
    if data is None:
        return "is missing"
    if len(data) != shard.size:
        return f"has {len(data)} bytes, manifest says {shard.size}"
    if hashlib.sha256(data).hexdigest() != shard.sha256:
        return "does not match its sha256"
    return ""
