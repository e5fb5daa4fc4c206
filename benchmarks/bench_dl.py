"""Speed of the DL stage on the embedded synthetic scenes, next to a naive dense reference.

Figures (2 CPU threads, batch 32 scenes, median of >= 5 repeats after warm-up):
- `speedup_vs_eager_fp32`: scenes/s of a training epoch (DataLoader + forward + backward + AdamW) with the
  default profile's trainer settings over the same epoch in eager fp32 with every scene featurised at every
  step (the trainer before the graph cache), same scenes, same batches, epochs interleaved; beside them the
  default settings under bf16 autocast (`trainer.precision=bf16-mixed`), `bf16_over_default`, and (not in
  `--quick`: compiling takes minutes) the default settings with the model under `torch.compile(dynamic=True)`,
  `compiled_over_default`, its one-off compilation timed apart; and `roofline_bound_over_eager`, an epoch's
  FLOPs at the fp32 matmul ceiling over eager fp32: the most that any lever keeping the model's FLOPs can buy;
- `forward_flop_shares`: where the default model's forward FLOPs are (temporal, local, global, decoder);
- featurisation: serial, and through `make_loader` with 2 workers;
- the default model: training (forward + backward + AdamW step) and inference scenes/s;
- the naive reference of the same size: every agent attends to all agents and lane segments of its
  scene (no radius, no top-k) with textbook eq. 1 (keys and values projected for every source and
  every stacked type);
- achieved GFLOP/s of each (FLOPs counted by `FlopCounterMode`) against an fp32 matmul.

Run: `python -m benchmarks.bench_dl [--quick]`; prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from hybrid.data.config import SyntheticConfig
from hybrid.data.dataset import make_loader
from hybrid.data.features import Batch, collate, featurise
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.dl.attention import TypedAttention
from hybrid.dl.config import ModelConfig, TrainerConfig
from hybrid.dl.inputs import loader_kwargs
from hybrid.dl.losses import trajectory_loss
from hybrid.dl.model import HeteroGraphTransformer
from hybrid.dl.module import decay_groups
from hybrid.runtime import configure_threads

BATCH_SIZE = 32
NAIVE_BATCH_SIZE = 8  # the dense reference is ~30x slower: fewer scenes per step keep the run short
THREADS = 2
DENSE = {"local_radius": 1e9, "max_agent_neighbors": 1 << 20, "max_lane_neighbors": 1 << 20}


class TextbookTypedAttention(TypedAttention):
    """Eq. 1 as written: keys and values of every source for every type, then the combination."""

    def forward(self, centre: torch.Tensor, sources: torch.Tensor, membership: torch.Tensor) -> torch.Tensor:
        m, s, _ = sources.shape
        g, h = self.num_types, self.num_heads
        query = (torch.einsum("md,gde->mge", centre, self.query_weight) + self.query_bias).view(m, g, h, -1)
        key = torch.einsum("msi,gie->mgse", sources, self.key_weight).view(m, g, s, h, -1)
        value = (torch.einsum("msi,gie->mgse", sources, self.value_weight) + self.value_bias[:, None]).view(
            m, g, s, h, -1
        )
        scores = torch.einsum("mghe,mgshe->mghs", query, key) / math.sqrt(query.shape[-1])
        mask = membership.permute(0, 2, 1)[:, :, None, :]
        weights = torch.softmax(scores.masked_fill(~mask, torch.finfo(scores.dtype).min), -1) * mask
        aggregated = torch.einsum("mghs,mgshe->mghe", weights, value).reshape(m, g, -1)
        if g == 1:
            return aggregated[:, 0]
        present = membership.any(1)
        type_scores = self.type_score(aggregated).squeeze(-1).masked_fill(~present, torch.finfo(scores.dtype).min)
        return ((torch.softmax(type_scores, 1) * present)[..., None] * aggregated).sum(1)


def naive_reference(model: HeteroGraphTransformer) -> HeteroGraphTransformer:
    """The same model (same parameters) with every attention computed the textbook way."""
    for module in model.modules():
        if type(module) is TypedAttention:
            module.__class__ = TextbookTypedAttention
    return model


def median_seconds(work: Callable[[], object], repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        work()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def count_flops(work: Callable[[], object]) -> int:
    with FlopCounterMode(display=False) as counter:
        work()
    return counter.get_total_flops()


def matmul_gflops(repeats: int, size: int = 1024) -> float:
    a, b = torch.randn(size, size), torch.randn(size, size)
    return 2 * size**3 / median_seconds(lambda: a @ b, repeats) / 1e9


def model_speed(model: HeteroGraphTransformer, batch: Batch, repeats: int) -> dict[str, float]:
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, fused=True)  # as TrajectoryModule

    def train_step() -> None:
        output = model(batch)
        loss = trajectory_loss(output, batch.future, batch.future_valid, "endpoint", "soft")["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    def forward() -> None:
        with torch.inference_mode():
            model(batch)

    matmul = matmul_gflops(repeats)  # measured next to each row: the machine's load drifts during a run
    model.train()
    train_seconds = median_seconds(train_step, repeats)
    train_flops = count_flops(train_step)
    model.eval()
    forward_seconds = median_seconds(forward, repeats)
    forward_flops = count_flops(forward)
    scenes = len(batch.scene_ids)
    return {
        "train_scenes_per_s": scenes / train_seconds,
        "forward_scenes_per_s": scenes / forward_seconds,
        "train_gflops_per_s": train_flops / train_seconds / 1e9,
        "forward_gflops_per_s": forward_flops / forward_seconds / 1e9,
        "train_gflop_per_step": train_flops / 1e9,
        "matmul_fp32_gflops_per_s": matmul,
        "train_fraction_of_matmul": train_flops / train_seconds / 1e9 / matmul,
    }


def default_profile() -> tuple[ModelConfig, TrainerConfig, int]:
    """The model, trainer and DataLoader workers of `profile=default`, composed as `hybrid.train` does."""
    from hydra import compose, initialize_config_dir

    from hybrid.config import register_configs, to_config

    register_configs()
    with initialize_config_dir(version_base="1.3", config_dir=str(Path(__file__).parents[1] / "conf")):
        cfg = to_config(compose("config", overrides=["profile=default"]))
    return cfg.model, cfg.trainer, cfg.data.num_workers


def training_speedup(scenes: list, repeats: int, compiled: bool) -> dict[str, float]:
    """Training-epoch throughput of the default trainer settings vs eager fp32 featurised per step.

    Both train the same initial model on the same batches (same loader seed); their epochs alternate, so
    the machine's load drifts over both alike. The one-off featurisation of the graph cache is timed apart,
    and so is the compilation of `compiled` (two warm-up epochs: batch shapes vary, and the first epoch's
    guards may recompile once with symbolic sizes).
    """
    model_cfg, trainer_cfg, workers = default_profile()
    eager = dataclasses.replace(trainer_cfg, cache_graphs=False, precision="32-true")
    initial = HeteroGraphTransformer(model_cfg).state_dict()
    variants: dict[str, Callable[[], object]] = {}
    cache_seconds = compile_seconds = 0.0
    epoch_flops: dict[str, int] = {}
    bf16_mixed = dataclasses.replace(trainer_cfg, precision="bf16-mixed")
    runs = [("eager_fp32", eager), ("default", trainer_cfg), ("default_bf16", bf16_mixed)]
    for name, trainer in runs + ([("default_compiled", trainer_cfg)] if compiled else []):
        model = HeteroGraphTransformer(model_cfg)
        model.load_state_dict(initial)
        model.train()
        decay, no_decay = decay_groups(model)
        optimizer = torch.optim.AdamW(
            [{"params": decay, "weight_decay": trainer.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
            lr=trainer.lr,
            fused=True,
        )
        started = time.perf_counter()
        loader = make_loader(
            scenes,
            trainer.batch_size,
            True,
            workers,
            seed=0,
            **loader_kwargs(model_cfg),
            cache_graphs=trainer.cache_graphs,
            cache_budget_mib=trainer.graph_cache_mib,
        )
        if name == "default" and trainer.cache_graphs:
            cache_seconds = time.perf_counter() - started
        bf16 = trainer.precision.startswith("bf16")
        forward = torch.compile(model, dynamic=True) if name == "default_compiled" else model

        def epoch(forward=forward, optimizer=optimizer, loader=loader, bf16=bf16, trainer=trainer) -> None:
            for batch in loader:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                    output = forward(batch)
                    loss = trajectory_loss(
                        output, batch.future, batch.future_valid, trainer.winner_criterion, trainer.mode_target
                    )["loss"]
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()

        started = time.perf_counter()
        if name in ("eager_fp32", "default"):  # not under the compiler, which a dispatch mode would disturb
            epoch_flops[name] = count_flops(epoch)  # the warm-up, not timed
        else:
            epoch()  # warm-up: starts the workers, allocator and kernels
        if name == "default_compiled":
            epoch()
            compile_seconds = time.perf_counter() - started
        variants[name] = epoch
    seconds: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(repeats):
        for name, epoch in variants.items():
            start = time.perf_counter()
            epoch()
            seconds[name].append(time.perf_counter() - start)
    rate = {name: len(scenes) / statistics.median(times) for name, times in seconds.items()}
    ceiling = matmul_gflops(repeats)
    eager_gflops_per_s = epoch_flops["eager_fp32"] / statistics.median(seconds["eager_fp32"]) / 1e9
    compiled_rates = {}
    if compiled:
        compiled_rates = {
            "default_compiled_scenes_per_s": rate["default_compiled"],
            "compiled_over_default": rate["default_compiled"] / rate["default"],
            "compile_warmup_seconds": compile_seconds,
        }
    return {
        "scenes": len(scenes),
        "batch_size": trainer_cfg.batch_size,
        "loader_workers": workers,
        "precision": trainer_cfg.precision,
        "cache_graphs": trainer_cfg.cache_graphs,
        "eager_fp32_scenes_per_s": rate["eager_fp32"],
        "default_scenes_per_s": rate["default"],
        "graph_cache_seconds_per_scene": cache_seconds / len(scenes),
        "speedup_vs_eager_fp32": rate["default"] / rate["eager_fp32"],
        "default_bf16_scenes_per_s": rate["default_bf16"],
        "bf16_over_default": rate["default_bf16"] / rate["default"],
        **compiled_rates,
        "epoch_gflop": epoch_flops["default"] / 1e9,
        "eager_fp32_gflops_per_s": eager_gflops_per_s,
        "matmul_fp32_gflops_per_s": ceiling,
        "roofline_bound_over_eager": ceiling / eager_gflops_per_s,
    }


def forward_flop_shares(model: HeteroGraphTransformer, batch: Batch) -> dict[str, float]:
    """The share of one forward's FLOPs spent in each top-level part of the model (temporal, local, ...)."""
    model.eval()
    with torch.inference_mode(), FlopCounterMode(display=False, depth=2) as counter:
        model(batch)
    prefix = f"{type(model).__name__}."
    total = counter.get_total_flops()
    return {
        name.removeprefix(prefix): sum(counts.values()) / total
        for name, counts in counter.get_flop_counts().items()
        if name.startswith(prefix) and "." not in name.removeprefix(prefix) and sum(counts.values())
    }


def loader_speed(scenes: list, repeats: int) -> dict[str, float]:
    serial = median_seconds(lambda: [featurise(s) for s in scenes], repeats=3, warmup=1)
    loader = make_loader(scenes, BATCH_SIZE, shuffle=True, num_workers=2, seed=0)
    workers = median_seconds(lambda: list(loader), repeats=max(repeats // 2, 2), warmup=1)
    return {
        "featurise_serial_scenes_per_s": len(scenes) / serial,
        "loader_2_workers_scenes_per_s": len(scenes) / workers,
    }


def run(quick: bool = False) -> dict:
    configure_threads(THREADS)
    torch.manual_seed(0)
    repeats = 5 if quick else 7
    scenes = generate_scenes(SyntheticConfig(), num_observed=20, num_future=30, dt=0.1, seed=0, count=4 * BATCH_SIZE)
    cfg = ModelConfig()
    batch = collate([(i, featurise(s)) for i, s in enumerate(scenes[:BATCH_SIZE])])
    dense_batch = collate([(i, featurise(s, **DENSE)) for i, s in enumerate(scenes[:NAIVE_BATCH_SIZE])])
    results: dict = {
        "threads": THREADS,
        "batch_scenes": BATCH_SIZE,
        "naive_batch_scenes": NAIVE_BATCH_SIZE,
        "agents_per_scene": batch.num_agents / BATCH_SIZE,
        "lanes_per_scene": sum(len(s.lanes) for s in scenes[:BATCH_SIZE]) / BATCH_SIZE,
        "local_sources_per_agent": float(
            batch.agent_neighbor_valid.sum(1).float().mean() + batch.lane_valid.sum(1).float().mean()
        ),
        "dense_sources_per_agent": float(
            dense_batch.agent_neighbor_valid.sum(1).float().mean() + dense_batch.lane_valid.sum(1).float().mean()
        ),
    }
    results["model"] = model_speed(HeteroGraphTransformer(cfg), batch, repeats)
    results["forward_flop_shares"] = forward_flop_shares(HeteroGraphTransformer(cfg), batch)
    results["naive_dense"] = model_speed(naive_reference(HeteroGraphTransformer(cfg)), dense_batch, repeats)
    if not quick:
        paper = ModelConfig(num_temporal_layers=3, num_local_layers=1, num_global_layers=3)
        results["paper_profile"] = model_speed(HeteroGraphTransformer(paper), batch, repeats)
    results.update(loader_speed(scenes, repeats))
    results["training"] = training_speedup(scenes[: (3 if quick else 6) * 16], max(repeats - 2, 3), not quick)
    results["speedup_vs_eager_fp32"] = results["training"]["speedup_vs_eager_fp32"]
    results["loader_over_training"] = results["loader_2_workers_scenes_per_s"] / results["model"]["train_scenes_per_s"]
    results["train_speedup_over_naive"] = (
        results["model"]["train_scenes_per_s"] / results["naive_dense"]["train_scenes_per_s"]
    )
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, no paper-profile row")
    print(json.dumps(run(parser.parse_args().quick), indent=2))
