"""The LightningModule: WTA Laplace training, val minADE/minFDE/MR, AdamW with warm-up + cosine.

Its metrics are logged under `dl/`: a row run's own `val_*` metrics are the evaluation of the best
checkpoint, and an epoch's value logged under the same name would shadow them in MLflow.
"""

from __future__ import annotations

import math
from dataclasses import asdict

import lightning as L
import torch
from torch import nn

from hybrid.data.features import Batch
from hybrid.dl.config import ModelConfig, TrainerConfig
from hybrid.dl.losses import accuracy_sums, trajectory_loss
from hybrid.dl.model import HeteroGraphTransformer, ModelOutput


def decays(module: nn.Module, name: str, parameter: nn.Parameter) -> bool:
    """HiVT's rule, by shape: every weight matrix decays (`nn.Linear`'s `[out, in]` and the typed
    `[G, in, out]` Q/K/V of `TypedAttention` alike); biases, norm gains (vectors), learned tokens and
    positional tables, and embedding tables (rows looked up as vectors) do not."""
    if parameter.ndim < 2 or isinstance(module, nn.Embedding):
        return False
    return name == "weight" or name.endswith("_weight")


def decay_groups(model: nn.Module) -> tuple[list[nn.Parameter], list[nn.Parameter]]:
    """The parameters with and without weight decay (each parameter in exactly one list)."""
    decay, no_decay = [], []
    for module in model.modules():
        for name, parameter in module.named_parameters(recurse=False):
            (decay if decays(module, name, parameter) else no_decay).append(parameter)
    return decay, no_decay


class TrajectoryModule(L.LightningModule):
    """Wraps `HeteroGraphTransformer`; the configs travel in the checkpoint as plain dicts."""

    def __init__(self, model_cfg: dict, trainer_cfg: dict) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.model_cfg = ModelConfig(**model_cfg)
        self.trainer_cfg = TrainerConfig(**trainer_cfg)
        self.model = HeteroGraphTransformer(self.model_cfg)
        self.register_buffer("_val_sums", torch.zeros(4), persistent=False)

    @staticmethod
    def from_configs(model_cfg: ModelConfig, trainer_cfg: TrainerConfig) -> TrajectoryModule:
        return TrajectoryModule(asdict(model_cfg), asdict(trainer_cfg))

    def forward(self, batch: Batch) -> ModelOutput:
        return self.model(batch)

    def loss(self, batch: Batch, output: ModelOutput) -> dict[str, torch.Tensor]:
        return trajectory_loss(
            output, batch.future, batch.future_valid, self.trainer_cfg.winner_criterion, self.trainer_cfg.mode_target
        )

    def training_step(self, batch: Batch, batch_idx: int) -> torch.Tensor:
        losses = self.loss(batch, self(batch))
        size = len(batch.scene_ids)
        self.log("dl/train_loss", losses["loss"], batch_size=size, prog_bar=True, on_step=True, on_epoch=True)
        self.log("dl/train_regression", losses["regression"], batch_size=size, on_epoch=True)
        self.log("dl/train_classification", losses["classification"], batch_size=size, on_epoch=True)
        return losses["loss"]

    def on_validation_epoch_start(self) -> None:
        self._val_sums.zero_()

    def validation_step(self, batch: Batch, batch_idx: int) -> None:
        output = self(batch)
        losses = self.loss(batch, output)
        self.log("dl/val_loss", losses["loss"], batch_size=len(batch.scene_ids), prog_bar=True, sync_dist=True)
        scored = batch.focal & batch.future_valid[:, -1]  # as hybrid.eval.evaluate scores them
        self._val_sums += accuracy_sums(
            output.location, batch.future, batch.future_valid, scored, self.trainer_cfg.miss_threshold
        )

    def on_validation_epoch_end(self) -> None:
        sums = self.trainer.strategy.reduce(self._val_sums.clone(), reduce_op="sum")
        if sums[3] == 0:  # only the sanity check sees a part of the val set without a scored agent
            return
        self.log("dl/val_minADE", sums[0] / sums[3], prog_bar=True)
        self.log("dl/val_minFDE", sums[1] / sums[3], prog_bar=True)
        self.log("dl/val_MR", sums[2] / sums[3])

    def configure_optimizers(self) -> dict:
        decay, no_decay = decay_groups(self.model)
        optimizer = torch.optim.AdamW(
            [
                {"params": decay, "weight_decay": self.trainer_cfg.weight_decay},
                {"params": no_decay, "weight_decay": 0.0},
            ],
            lr=self.trainer_cfg.lr,
            fused=True,  # one kernel over all parameters: the per-tensor loop costs ~10% of a CPU step
        )
        total = max(int(self.trainer.estimated_stepping_batches), 1)
        warmup = int(self.trainer_cfg.warmup_fraction * total)

        def factor(step: int) -> float:
            if step < warmup:
                return (step + 1) / warmup
            return 0.5 * (1.0 + math.cos(math.pi * min(step - warmup, total - warmup) / max(total - warmup, 1)))

        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
