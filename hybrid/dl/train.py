"""`fit`: train the heterogeneous graph Transformer with Lightning and return the best checkpoint."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO
from lightning.pytorch.strategies import DDPStrategy

from hybrid.core.validation import ConfigError
from hybrid.data.dataset import make_loader
from hybrid.data.scene import Scene
from hybrid.dl.config import ModelConfig, TrainerConfig
from hybrid.dl.inputs import check_scenes, loader_kwargs
from hybrid.dl.module import TrajectoryModule
from hybrid.dl.progress import LabelledProgressBar


class AtomicCheckpointIO(TorchCheckpointIO):
    """Writes each checkpoint to a temporary file and renames it, so no reader sees half a file."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: str | Path, storage_options: Any = None) -> None:
        path = Path(path)
        temporary = path.with_name(f"{path.name}.tmp")
        super().save_checkpoint(checkpoint, temporary, storage_options)
        os.replace(temporary, path)


def trainer_strategy(name: str) -> str | DDPStrategy:
    """`ddp` tolerates parameters a step leaves unused (an aggregation over one type skips its type scores)."""
    return DDPStrategy(find_unused_parameters=True) if name == "ddp" else name


def fit(
    train_scenes: list[Scene],
    val_scenes: list[Scene],
    model_cfg: ModelConfig,
    trainer_cfg: TrainerConfig,
    seed: int,
    out_dir: Path,
    logger: Any = None,
    num_workers: int = 2,
    progress: bool = True,
    label: str = "DL training",
) -> Path:
    """Train on `train_scenes`, validate every epoch, keep the best (val_minFDE) and last checkpoints.

    `logger` is any Lightning logger (e.g. MLFlowLogger); without one nothing is logged. Returns the
    path of the best checkpoint under `out_dir/checkpoints`. A `last.ckpt` already there (a killed run)
    is resumed: its epochs, optimiser and best-checkpoint tracking carry on.
    """
    check_scenes(train_scenes, model_cfg, "train")
    check_scenes(val_scenes, model_cfg, "val")
    if not any((s.agents.focal & s.agents.valid[:, s.current_step] & s.agents.valid[:, -1]).any() for s in val_scenes):
        raise ConfigError(
            "config key 'data.num_val': no val scene has a focal agent observed now with a valid final step, "
            "so val_minFDE is undefined"
        )
    L.seed_everything(seed, workers=True)
    out_dir = Path(out_dir)
    module = TrajectoryModule.from_configs(model_cfg, trainer_cfg)
    graph = loader_kwargs(model_cfg) | {
        "cache_graphs": trainer_cfg.cache_graphs,
        "cache_budget_mib": trainer_cfg.graph_cache_mib,
    }
    train_loader = make_loader(train_scenes, trainer_cfg.batch_size, True, num_workers, seed, **graph)
    val_loader = make_loader(val_scenes, trainer_cfg.batch_size, False, num_workers, seed, **graph)
    checkpoint = ModelCheckpoint(
        dirpath=out_dir / "checkpoints",
        filename="best-{epoch:03d}",
        monitor="dl/val_minFDE",
        mode="min",
        save_top_k=1,
        save_last=True,
    )
    callbacks: list[L.Callback] = [checkpoint]
    if logger is not None:
        callbacks.append(LearningRateMonitor(logging_interval="epoch"))
    if progress:
        callbacks.append(LabelledProgressBar(label))  # `label`, epoch e/E: the console's one bar style
    trainer = L.Trainer(
        max_epochs=trainer_cfg.max_epochs,
        accelerator=trainer_cfg.accelerator,
        devices=trainer_cfg.devices,
        strategy=trainer_strategy(trainer_cfg.strategy),
        precision=trainer_cfg.precision,
        # on CPU, multi-threaded gather/scatter backward sums in thread order: same seed, other weights
        deterministic=trainer_cfg.accelerator == "cpu",
        logger=logger if logger is not None else False,
        callbacks=callbacks,
        plugins=[AtomicCheckpointIO()],
        enable_progress_bar=progress,
        enable_model_summary=progress,
        log_every_n_steps=min(trainer_cfg.log_every_n_steps, len(train_loader)),
        default_root_dir=out_dir,
    )
    last = out_dir / "checkpoints" / "last.ckpt"  # left by an interrupted run of this config: resume from it
    trainer.fit(module, train_loader, val_loader, ckpt_path=last if last.exists() else None)
    if not checkpoint.best_model_path:
        raise RuntimeError(f"training wrote no best checkpoint under {out_dir / 'checkpoints'}")
    return Path(checkpoint.best_model_path)
