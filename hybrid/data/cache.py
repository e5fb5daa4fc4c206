"""Sharded on-disk cache of parsed or generated scenes, keyed by a hash of the data config.

Layout of a cache directory: `<split>-<index>.pkl` shards of up to `SHARD_SIZE` scenes (pickle
protocol 5) and `manifest.json`, written last. Every file is written to a temp file and moved
into place with `os.replace`, and the manifest records each shard's size and sha256, so a
cache that a crash left half-written is detected on read and rebuilt instead of half-loaded.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import pickle
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path

from hybrid import __version__
from hybrid.data.scene import Scene
from hybrid.files import atomic_write

CACHE_FORMAT_VERSION = 1  # bump when the shard layout changes (the Scene model is in the code hash)
SHARD_SIZE = 1000
MANIFEST_NAME = "manifest.json"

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


def write_cache(
    directory: str | Path,
    splits: Mapping[str, list[Scene]],
    config_hash: str,
    extra: dict | None = None,
    shard_size: int = SHARD_SIZE,
) -> Manifest:
    """Write the splits as shards, then the manifest; returns the manifest."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    # an old manifest would vouch for shards that are about to be replaced
    (directory / MANIFEST_NAME).unlink(missing_ok=True)
    shards = []
    for split, scenes in splits.items():
        for index, start in enumerate(range(0, len(scenes), shard_size)):
            chunk = scenes[start : start + shard_size]
            data = pickle.dumps(chunk, protocol=5)
            name = f"{split}-{index:05d}.pkl"
            atomic_write(directory / name, data)
            shards.append(Shard(name, split, len(chunk), len(data), hashlib.sha256(data).hexdigest()))
    manifest = Manifest(
        config_hash=config_hash,
        counts={split: len(scenes) for split, scenes in splits.items()},
        shards=shards,
        extra=dict(extra or {}),
        created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        code_version=__version__,
    )
    atomic_write(directory / MANIFEST_NAME, manifest.to_json().encode())
    current = {shard.name for shard in shards}
    for stale in directory.glob("*.pkl"):
        if stale.name not in current:
            stale.unlink(missing_ok=True)
    return manifest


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


def read_cache(directory: str | Path, config_hash: str) -> dict[str, list[Scene]] | None:
    """The cached splits, or None (with a logged reason) when absent, stale or damaged."""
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
    splits: dict[str, list[Scene]] = {split: [] for split in manifest.counts}
    for shard in manifest.shards:
        path = directory / shard.name
        data = path.read_bytes() if path.exists() else None
        problem = _shard_problem(data, shard)
        if problem:
            log.warning("scene cache shard %s %s: rebuilding the cache", path, problem)
            return None
        try:
            splits[shard.split].extend(pickle.loads(data))
        except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, KeyError) as error:
            log.warning("scene cache shard %s cannot be unpickled (%s): rebuilding the cache", path, error)
            return None
    wrong = {split: len(scenes) for split, scenes in splits.items() if len(scenes) != manifest.counts[split]}
    if wrong:
        log.warning(
            "scene cache %s holds %s scenes, manifest says %s: rebuilding it",
            directory,
            wrong,
            manifest.counts,
        )
        return None
    return splits


def _shard_problem(data: bytes | None, shard: Shard) -> str:
    if data is None:
        return "is missing"
    if len(data) != shard.size:
        return f"has {len(data)} bytes, manifest says {shard.size}"
    if hashlib.sha256(data).hexdigest() != shard.sha256:
        return "does not match its sha256"
    return ""
