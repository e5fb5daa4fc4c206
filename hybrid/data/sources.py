"""The one entry point from a `DataConfig` to train/val/test lists of scenes, cached on disk.

Each `data.name` is a `SceneSource` registered in `SOURCES`: a `GeneratedSource` (scenes from a seed) or a
`FileSource` (scenes parsed from `data.root`); a new source is one such class plus a `conf/data/` yaml.

Synthetic scenes are generated with one seed per split derived from `data.seed`, so a split
does not change when another split's size does. Argoverse files are split by the dataset's own
train/val/test folders when `data.root` has them, otherwise by a seeded shuffle of the sorted
file list that fills val first, then test, then train (one scenario still makes a val split).
Either way the result is cached under `data.cache_dir/<hash>/` and reused while the hash of
the config, the file list and the loader code is unchanged.

Only the test split is never scored, so only there may a file hold the observed steps alone (the
released AV1 `test_obs`); `load_prediction_scenes` reads what `hybrid.predict` predicts the same way.

Argoverse files are parsed in `data.num_workers` processes, a few small chunks in flight at a time,
and each scene goes to the cache writer as it arrives in file order, so preparing a dataset of any
size holds about one shard per split. The splits come back as lazy `SceneShards` over the cache.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import itertools
import logging
import math
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import ClassVar

import numpy as np

from hybrid.core.console import progress as console_progress
from hybrid.core.files import file_lock
from hybrid.core.hashing import FileDigests, code_hash, config_hash
from hybrid.core.registry import Registry
from hybrid.core.validation import ConfigError
from hybrid.data.argoverse1 import AV1_DT, load_av1_csv
from hybrid.data.argoverse1_map import add_av1_map, map_fingerprint
from hybrid.data.cache import CACHE_FORMAT_VERSION, CacheWriter, SceneShards, read_cache, read_manifest
from hybrid.data.config import DataConfig
from hybrid.data.errors import DataError, SkipReport
from hybrid.data.scene import Scene

SPLITS = ("train", "val", "test")
# folder names of the splits in the released datasets (AV1: train, val, test_obs; AV2: train, val, test)
SPLIT_FOLDERS = {"train": ("train",), "val": ("val", "validation"), "test": ("test", "test_obs")}
# the module whose import closure (every loader, the generator, Scene, the cache) keys the cached scenes
LOADER_MODULE = "hybrid.data.sources"
DIGEST_MEMO = "file_digests.json"  # in data.cache_dir: content digests of input files by (path, size, mtime)
MAP_KEYS = ("map_root", "map_radius")  # hashed only when data.map_root is set, so map-free keys stay as they were
NOT_HASHED = ("cache_dir", "num_workers")  # they change where and how fast, not what
UNSCORED_SPLITS = ("test",)  # splits whose files may lack the future (no metric reads it)
CHUNK_SIZE = 16  # files per worker task: small, so few parsed scenes wait in flight
CHUNKS_IN_FLIGHT = 2  # per worker: one being parsed, one queued

log = logging.getLogger(__name__)


@dataclasses.dataclass
class LoadedData:
    splits: dict[str, SceneShards]  # train / val / test, read lazily from the cache
    manifest_hash: str  # the cache key: hash of the data config, the input files and the loader code
    skipped: SkipReport
    cache_dir: Path


class SceneSource(abc.ABC):
    """A `data.name`: what it needs in the config, what keys its cache, and how it writes its scenes."""

    reads_files: ClassVar[bool]  # its scenes come from files under `data.root` (which it then needs)
    unused_keys: ClassVar[tuple[str, ...]]  # `data.*` keys it never reads, left out of the cache key
    takes_map_root: ClassVar[bool] = False  # `data.map_root` (separate map files) applies to it

    @abc.abstractmethod
    def inputs(self, cfg: DataConfig) -> tuple[dict[str, list[Path]], list]:
        """The input items of each split and their fingerprint, the input part of the cache key."""

    @abc.abstractmethod
    def write(
        self, cfg: DataConfig, items: dict[str, list[Path]], add: Callable[[str, Scene], None], progress: bool
    ) -> SkipReport:
        """`add(split, scene)` every scene of every split, in order; the bad inputs that were skipped."""


SOURCES: Registry[type[SceneSource]] = Registry("data.name")


class GeneratedSource(SceneSource):
    """Scenes made from `data.seed` alone, with one independent seed per split (`split_seed`)."""

    reads_files = False
    unused_keys = ("root",)

    @abc.abstractmethod
    def generate(self, cfg: DataConfig, seed: int, count: int, progress: bool) -> list[Scene]:
        """`count` scenes of one split from its `seed`."""

    def inputs(self, cfg: DataConfig) -> tuple[dict[str, list[Path]], list]:
        return {}, []

    def write(
        self, cfg: DataConfig, items: dict[str, list[Path]], add: Callable[[str, Scene], None], progress: bool
    ) -> SkipReport:
        for split in SPLITS:
            for scene in self.generate(cfg, split_seed(cfg.seed, split), getattr(cfg, f"num_{split}"), progress):
                add(split, scene)
        return SkipReport()


@SOURCES.register("synthetic")
class SyntheticSource(GeneratedSource):
    """The embedded generator (`hybrid/data/synthetic/`, knobs in `data.synthetic`)."""

    def generate(self, cfg: DataConfig, seed: int, count: int, progress: bool) -> list[Scene]:
        # imported on use: the generator is the synthetic source's own dependency
        from hybrid.data.synthetic.generate import generate_scenes

        return generate_scenes(cfg.synthetic, cfg.num_observed, cfg.num_future, cfg.dt, seed, count, progress)


class FileSource(SceneSource):
    """Scenes parsed from the items under `data.root`, split by its folders or by `data.seed` (`assign_splits`),
    in `data.num_workers` processes."""

    reads_files = True
    unused_keys = ("synthetic",)
    dt: ClassVar[float]  # s, the release's sampling step, which `data.dt` must match

    @abc.abstractmethod
    def list_items(self, directory: Path) -> list[Path]:
        """The sorted items (files or folders, one scenario each) under `directory`."""

    @abc.abstractmethod
    def load(self, path: Path, num_observed: int, num_future: int, require_future: bool) -> Scene:
        """One item as a scene; a DataError names the file and the field when it is bad."""

    def check_dt(self, cfg: DataConfig) -> None:
        if not math.isclose(cfg.dt, self.dt):
            raise ConfigError(f"config key 'data.dt' = {cfg.dt!r} must be {self.dt} for {cfg.name} (10 Hz)")

    def inputs(self, cfg: DataConfig) -> tuple[dict[str, list[Path]], list]:
        self.check_dt(cfg)
        items = assign_splits(cfg)
        digests = FileDigests(Path(cfg.cache_dir) / DIGEST_MEMO)
        fingerprint = [
            [split, str(path.relative_to(cfg.root)), digests.digest(path)] for split in SPLITS for path in items[split]
        ]
        if cfg.map_root:
            fingerprint.append(["map_files", *_map_fingerprint(cfg, digests)])
        digests.save()
        return items, fingerprint

    def write(
        self, cfg: DataConfig, items: dict[str, list[Path]], add: Callable[[str, Scene], None], progress: bool
    ) -> SkipReport:
        return _parse(cfg, items, add, progress)


@SOURCES.register("av1")
class AV1Source(FileSource):
    """Argoverse 1 forecasting CSVs, with the HD maps of `data.map_root` when it is set."""

    dt = AV1_DT
    takes_map_root = True

    def list_items(self, directory: Path) -> list[Path]:
        return sorted(directory.rglob("*.csv"))

    def load(self, path: Path, num_observed: int, num_future: int, require_future: bool) -> Scene:
        return load_av1_csv(path, num_observed, num_future, require_future=require_future)


@SOURCES.register("av2")
class AV2Source(FileSource):
    """Argoverse 2 motion-forecasting scenario folders (a scenario parquet and its map JSON each)."""

    dt = 0.1

    def list_items(self, directory: Path) -> list[Path]:
        return sorted({path.parent for path in directory.rglob("scenario_*.parquet")})

    def load(self, path: Path, num_observed: int, num_future: int, require_future: bool) -> Scene:
        # imported on use: av2 is an optional extra that only this source needs
        from hybrid.data.argoverse2 import load_av2_scenario

        return load_av2_scenario(path, num_observed, num_future, require_future=require_future)


def check_source(cfg: DataConfig) -> None:
    """`data.name` is a registered source, with a root when it reads files and a map root only where it takes
    one: checked when the config is built (`hybrid.config.to_config`), here beside the registry."""
    source = SOURCES[cfg.name]
    if source.reads_files and not cfg.root:
        raise ConfigError(f"config key 'data.root' must point at the {cfg.name} dataset (data={cfg.name})")
    if cfg.map_root is not None and not source.takes_map_root:
        takers = ", ".join(f"data={name}" for name, entry in SOURCES.items() if entry.takes_map_root)
        raise ConfigError(f"config key 'data.map_root' applies to {takers} only (data={cfg.name} brings its own maps)")


def load_splits(cfg: DataConfig, progress: bool = True) -> LoadedData:
    """Scenes of every split for `cfg`, from the cache when it matches, else built and cached."""
    check_source(cfg)  # a DataConfig built in code has not been through `to_config`
    source = SOURCES[cfg.name]()
    items, fingerprint = source.inputs(cfg)
    key = data_hash(cfg, fingerprint)
    cache_dir = Path(cfg.cache_dir) / key
    with file_lock(cache_dir.with_name(f"{key}.lock")):  # commands started together build it once
        loaded = _read_loaded(cache_dir, key)  # built by another command while this one waited
        if loaded is not None:
            return loaded
        writer = CacheWriter(cache_dir, key, SPLITS)
        skipped = source.write(cfg, items, writer.add, progress)
        if skipped:
            log.warning("%s: %s", cfg.name, skipped.summary())
        writer.finish(extra={"source": cfg.name, "skipped": skipped.to_dict()})
        log.info("cached %s scenes in %s", writer.counts, cache_dir)
        loaded = _read_loaded(cache_dir, key)
    if loaded is None:
        raise RuntimeError(f"the scene cache just written to {cache_dir} does not read back")
    return loaded


def _read_loaded(cache_dir: Path, key: str) -> LoadedData | None:
    cached = read_cache(cache_dir, key)
    if cached is None:
        return None
    cached = {split: cached[split] for split in SPLITS}
    skipped = SkipReport.from_dict(read_manifest(cache_dir).extra["skipped"])
    log.info("loaded %s scenes from %s", {s: len(v) for s, v in cached.items()}, cache_dir)
    return LoadedData(cached, key, skipped, cache_dir)


def data_hash(cfg: DataConfig, fingerprint: list) -> str:
    """Hash of what decides the scenes: the config keys that matter, the input files, the code."""
    source = SOURCES[cfg.name]
    unused = NOT_HASHED + source.unused_keys
    settings = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in unused}
    if source.reads_files:
        settings["root"] = str(Path(cfg.root).resolve())
    if cfg.map_root:
        settings["map_root"] = str(Path(cfg.map_root).resolve())
    else:
        for key in MAP_KEYS:
            settings.pop(key)
    payload = {"data": settings, "files": fingerprint, "code": code_hash(LOADER_MODULE)}
    return config_hash(CACHE_FORMAT_VERSION, payload)


def split_seed(seed: int, split: str) -> int:
    """An independent, fixed seed per split."""
    return int(np.random.SeedSequence([seed, SPLITS.index(split)]).generate_state(1)[0])


def assign_splits(cfg: DataConfig) -> dict[str, list[Path]]:
    """The items (`FileSource.list_items`) of each split, at most `num_<split>` each."""
    source = SOURCES[cfg.name]()
    root = Path(cfg.root)
    if not root.is_dir():
        raise ConfigError(f"config key 'data.root' = {cfg.root!r} is not a directory")
    wanted = {split: getattr(cfg, f"num_{split}") for split in SPLITS}
    folders = split_folders(root)
    if any(folders.values()):
        chosen = {}
        for split, folder in folders.items():
            found = source.list_items(folder) if folder else []
            order = np.random.default_rng(split_seed(cfg.seed, split)).permutation(len(found))
            chosen[split] = [found[i] for i in order[: wanted[split]]]
            if folder is None:
                log.info(
                    "%s has no %s folder (%s): the %s split is empty",
                    root,
                    split,
                    SPLIT_FOLDERS[split],
                    split,
                )
    else:
        found = source.list_items(root)
        order = np.random.default_rng(cfg.seed).permutation(len(found))
        shuffled = [found[i] for i in order]
        num_val = min(wanted["val"], len(shuffled))
        num_test = min(wanted["test"], len(shuffled) - num_val)
        chosen = {
            "val": shuffled[:num_val],
            "test": shuffled[num_val : num_val + num_test],
            "train": shuffled[num_val + num_test : num_val + num_test + wanted["train"]],
        }
    if not any(chosen.values()) and any(wanted.values()):
        raise ConfigError(f"config key 'data.root' = {cfg.root!r} holds no {cfg.name} scenarios")
    for split in SPLITS:
        if len(chosen[split]) < wanted[split]:
            log.info(
                "data.num_%s = %d but %s offers %d: using %d",
                split,
                wanted[split],
                root,
                len(chosen[split]),
                len(chosen[split]),
            )
    return chosen


def split_folders(root: Path) -> dict[str, Path | None]:
    """The folder of each split under `root`, by the released datasets' names; None where absent."""
    return {split: next((root / n for n in SPLIT_FOLDERS[split] if (root / n).is_dir()), None) for split in SPLITS}


def _map_fingerprint(cfg: DataConfig, digests: FileDigests) -> list[list]:
    """The map files as part of the cache key: a different map is a different dataset."""
    if not Path(cfg.map_root).is_dir():
        raise ConfigError(f"config key 'data.map_root' = {cfg.map_root!r} is not a directory")
    fingerprint = map_fingerprint(cfg.map_root, digests)
    if not fingerprint:
        raise ConfigError(
            f"config key 'data.map_root' = {cfg.map_root!r} holds no Argoverse 1 map files "
            "(argoverse-api's map_files/: pruned_argoverse_*_vector_map.xml and the *.npy rasters)"
        )
    return fingerprint


def _load_one(
    source: FileSource,
    num_observed: int,
    num_future: int,
    map_root: str | None,
    map_radius: float,
    path: Path,
    require_future: bool,
) -> Scene | DataError:
    """Parse one item; a DataError is returned, not raised, so the caller decides to skip or stop."""
    try:
        scene = source.load(path, num_observed, num_future, require_future=require_future)
        return add_av1_map(scene, map_root, map_radius) if map_root else scene
    except DataError as error:
        return error


def _parse(
    cfg: DataConfig, items: dict[str, list[Path]], add: Callable[[str, Scene], None], progress: bool
) -> SkipReport:
    """Parse every item and `add(split, scene)` it, in file order, in `num_workers` processes; honour
    `skip_invalid`. Each scene is handed over as it arrives, so the caller decides what stays in memory."""
    jobs = [(split, path) for split, paths in items.items() for path in paths]
    load = functools.partial(
        _load_one, SOURCES[cfg.name](), cfg.num_observed, cfg.num_future, cfg.map_root, cfg.map_radius
    )
    workers = cfg.num_workers if cfg.num_workers > 1 and len(jobs) > 1 else 1
    skipped = SkipReport()
    label = f"data: parsing {cfg.name} ({workers} worker{'s' if workers > 1 else ''})"
    results = ordered_map(load, [(path, split not in UNSCORED_SPLITS) for split, path in jobs], workers)
    bar = console_progress(results, desc=label, total=len(jobs), unit="scenario", enabled=progress)
    try:
        for (split, _), result in zip(jobs, bar, strict=True):
            if isinstance(result, DataError):
                if not cfg.skip_invalid:
                    raise result
                skipped.add(result)
            else:
                add(split, result)
    finally:
        results.close()  # stops the workers' queued chunks when a bad file ends the parse
    return skipped


def ordered_map(function: Callable, arguments: list[tuple], workers: int) -> Iterator:
    """`itertools.starmap(function, arguments)` in `workers` processes, in order, with few chunks in flight.

    `ProcessPoolExecutor.map` submits every chunk at once, so results pile up while the consumer writes;
    here a chunk is submitted only when an earlier one has been consumed, which bounds the scenes in memory.
    """
    if workers <= 1:
        yield from itertools.starmap(function, arguments)
        return
    chunks = iter([arguments[i : i + CHUNK_SIZE] for i in range(0, len(arguments), CHUNK_SIZE)])
    pool = ProcessPoolExecutor(workers)
    try:
        pending = deque(
            pool.submit(_map_chunk, function, chunk) for chunk in itertools.islice(chunks, CHUNKS_IN_FLIGHT * workers)
        )
        while pending:
            results = pending.popleft().result()
            chunk = next(chunks, None)
            if chunk is not None:
                pending.append(pool.submit(_map_chunk, function, chunk))
            yield from results
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _map_chunk(function: Callable, chunk: list[tuple]) -> list:
    return list(itertools.starmap(function, chunk))


def load_prediction_scenes(cfg: DataConfig, progress: bool = True) -> tuple[list[Scene], SkipReport]:
    """Every item of the test folder when `data.root` has split folders, else every item under it.

    Unlike `load_splits` this takes all of them (no `data.num_test` cap, a leaderboard file needs
    every sequence) and caches nothing: prediction reads each file once. Files may lack the future.
    """
    source = SOURCES[cfg.name]()
    if not source.reads_files:
        readers = " or ".join(f"data={name}" for name, entry in SOURCES.items() if entry.reads_files)
        raise ConfigError(f"config key 'data.name' = {cfg.name!r}: prediction files are for {readers}")
    source.check_dt(cfg)
    root = Path(cfg.root)
    if not root.is_dir():
        raise ConfigError(f"config key 'data.root' = {cfg.root!r} is not a directory")
    folders = split_folders(root)
    if any(folders.values()):
        if folders["test"] is None:
            raise ConfigError(
                f"config key 'data.root' = {cfg.root!r} has split folders but no test folder {SPLIT_FOLDERS['test']}"
            )
        root = folders["test"]
    items = source.list_items(root)
    if not items:
        raise ConfigError(f"config key 'data.root' = {cfg.root!r}: {root} holds no {cfg.name} scenarios")
    scenes: list[Scene] = []
    skipped = _parse(cfg, {"test": items}, lambda _, scene: scenes.append(scene), progress)
    if skipped:
        log.warning("%s: %s", cfg.name, skipped.summary())
    return scenes, skipped
