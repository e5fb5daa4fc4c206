"""Argoverse 2 at scale: preprocessing throughput by worker count, and peak memory while preparing and iterating.

The shared AV2 sample holds few scenarios, so a large set is built by replicating them under new scenario
ids: each replica is the scenario parquet with its `scenario_id` column rewritten and the map copied, in a
folder and files named after the new id, exactly as the released dataset lays them out.
- throughput: scenarios/s of `load_splits` building a fresh cache (parse in `data.num_workers` processes,
  write shards, check them back), at 1, 2 and all cores, median over repeats;
- memory: peak resident memory (VmHWM) of a fresh process that prepares the whole replicated set, and of
  one that iterates it from the cache, in file order and in the shard-shuffled training order, over the first
  half of its shards and over all of them (both beyond the reader's budget: the peak should not grow); beside
  it the resident memory after the imports and the size of the cache, which an in-memory dataset would add.
Every measurement runs in its own subprocess, so no figure inherits another's pages. The parse workers'
own memory is not in the figures: each holds at most one chunk of `CHUNK_SIZE` scenarios.

Run: `python -m benchmarks.bench_av2 [--quick]`; prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
AV2_SAMPLE = REPO.parent / "shared" / "data" / "av2"  # the shared real-data fixtures, read in place
COUNT, QUICK_COUNT = 10_000, 24  # scenarios in the replicated set
THROUGHPUT_COUNT, QUICK_THROUGHPUT_COUNT = 400, 24  # scenarios per throughput run
REPEATS, QUICK_REPEATS = 3, 1
REPLICA_NAMESPACE = uuid.UUID("5f0c4d1e-8c1b-4b7e-9a35-0d4b2a7f6c11")


def replicate_scenarios(source: Path, out: Path, count: int) -> list[Path]:
    """`count` scenario folders under `out`, cycling through the scenarios of `source` under new ids."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from hybrid.data.sources import AV2Source

    originals = AV2Source().list_items(source)
    if not originals:
        raise FileNotFoundError(f"no AV2 scenario folders (scenario_*.parquet) under {source}")
    tables = [pq.read_table(next(folder.glob("scenario_*.parquet"))) for folder in originals]
    maps = [next(folder.glob("log_map_archive_*.json")) for folder in originals]
    folders = []
    for index in range(count):
        table, map_file = tables[index % len(tables)], maps[index % len(maps)]
        original_id = table.column("scenario_id")[0].as_py()
        new_id = str(uuid.uuid5(REPLICA_NAMESPACE, f"{original_id}/{index}"))
        folder = out / new_id
        folder.mkdir(parents=True)
        column = table.schema.get_field_index("scenario_id")
        renamed = table.set_column(column, "scenario_id", pa.array([new_id] * table.num_rows, pa.string()))
        pq.write_table(renamed, folder / f"scenario_{new_id}.parquet")
        shutil.copyfile(map_file, folder / f"log_map_archive_{new_id}.json")
        folders.append(folder)
    return folders


def _status_mib(field: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"/proc/self/status has no {field}")


def _config(root: Path, cache: Path, count: int, workers: int):
    from hybrid.data.config import DataConfig

    # every scenario in train: the splits are read the same way, and one split shows the bound most plainly
    return DataConfig(
        name="av2",
        root=str(root),
        cache_dir=str(cache),
        num_observed=50,
        num_future=60,
        num_train=count,
        num_val=0,
        num_test=0,
        num_workers=workers,
    )


def measure_prepare(root: Path, cache: Path, count: int, workers: int) -> dict:
    """Runs in its own process: build the cache of `count` scenarios with `workers` parse processes."""
    from hybrid.data.sources import load_splits

    baseline = _status_mib("VmRSS")
    start = time.perf_counter()
    loaded = load_splits(_config(root, cache, count, workers), progress=False)
    seconds = time.perf_counter() - start
    train = loaded.splits["train"]
    return {
        "scenarios": len(train),
        "workers": workers,
        "seconds": seconds,
        "scenarios_per_s": len(train) / seconds,
        "shards": len(train.shards),
        "cache_mib": train.nbytes / 2**20,
        "baseline_rss_mib": baseline,
        "peak_rss_mib": _status_mib("VmHWM"),
    }


def measure_iterate(root: Path, cache: Path, count: int, shards: int) -> dict:
    """Runs in its own process: open the built cache and touch every scene of its first `shards` shards,
    in file and in training order."""
    import torch

    from hybrid.data.cache import SceneShards
    from hybrid.data.dataset import ShardShuffleSampler
    from hybrid.data.sources import load_splits

    baseline = _status_mib("VmRSS")
    split = load_splits(_config(root, cache, count, 1), progress=False).splits["train"]
    train = SceneShards(split.directory, split.shards[:shards], split.memory_budget)
    start = time.perf_counter()
    agents = sum(len(scene.agents) for scene in train)
    in_order = time.perf_counter() - start
    order = ShardShuffleSampler(train.shard_ranges(), torch.Generator().manual_seed(0))
    start = time.perf_counter()
    shuffled_agents = sum(len(train[index].agents) for index in order)
    shuffled = time.perf_counter() - start
    if shuffled_agents != agents:
        raise RuntimeError(f"the shuffled pass saw {shuffled_agents} agents, the ordered pass {agents}")
    return {
        "scenarios": len(train),
        "shards": len(train.shards),
        "agents": agents,
        "in_order_scenarios_per_s": len(train) / in_order,
        "shuffled_scenarios_per_s": len(train) / shuffled,
        "cache_mib": train.nbytes / 2**20,
        "memory_budget_mib": train.memory_budget / 2**20,
        "baseline_rss_mib": baseline,
        "peak_rss_mib": _status_mib("VmHWM"),
    }


def _child(*args: object) -> dict:
    command = [sys.executable, "-m", "benchmarks.bench_av2", "--child", *map(str, args)]
    done = subprocess.run(command, check=True, capture_output=True, text=True, cwd=REPO)
    return json.loads(done.stdout)


def run(quick: bool = False) -> dict:
    source = AV2_SAMPLE / "forecasting"
    if not source.is_dir():
        return {"found": False, "reason": f"no AV2 sample at {source}"}
    count = QUICK_COUNT if quick else COUNT
    throughput_count = QUICK_THROUGHPUT_COUNT if quick else THROUGHPUT_COUNT
    repeats = QUICK_REPEATS if quick else REPEATS
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="bench_av2_") as scratch:
        root, caches = Path(scratch) / "scenarios", Path(scratch) / "caches"
        start = time.perf_counter()
        replicate_scenarios(source, root, count)
        replicate_seconds = time.perf_counter() - start
        throughput = {}
        for workers in sorted({1, 2, cores}):
            runs = [
                _child("prepare", root, caches / f"w{workers}-r{repeat}", throughput_count, workers)
                for repeat in range(repeats)
            ]
            for repeat in range(repeats):
                shutil.rmtree(caches / f"w{workers}-r{repeat}")
            throughput[str(workers)] = {
                "scenarios_per_s": statistics.median(r["scenarios_per_s"] for r in runs),
                "runs": [r["scenarios_per_s"] for r in runs],
                "peak_rss_mib": max(r["peak_rss_mib"] for r in runs),
            }
        prepare = _child("prepare", root, caches / "all", count, cores)
        iterate = [
            _child("iterate", root, caches / "all", count, shards)
            for shards in sorted({max(1, prepare["shards"] // 2), prepare["shards"]})
        ]
    return {
        "found": True,
        "source_scenarios": len(list(source.rglob("scenario_*.parquet"))),
        "replicated_scenarios": count,
        "replicate_seconds": replicate_seconds,
        "cores": cores,
        "repeats": repeats,
        "throughput_scenarios": throughput_count,
        "throughput": throughput,
        "prepare": prepare,
        "iterate": iterate,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_COUNT} scenarios, one repeat")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        kind, root, cache, count, number = args.child  # number: parse workers, or shards to iterate
        measure = measure_prepare if kind == "prepare" else measure_iterate
        print(json.dumps(measure(Path(root), Path(cache), int(count), int(number))))
    else:
        print(json.dumps(run(args.quick), indent=2))
