"""Lightning's progress bar in the console's one bar style (hybrid/core/console.py), labelled with the
training it counts, so a sweep's console says which DL stage is training and at which epoch."""

from __future__ import annotations

from typing import Any

import lightning as L
from lightning.pytorch.callbacks.progress.tqdm_progress import Tqdm, TQDMProgressBar, convert_inf

from hybrid.core.console import progress


class LabelledProgressBar(TQDMProgressBar):
    """`<label>, epoch e/E` over the training batches, `<label>: validation` below it."""

    def __init__(self, label: str) -> None:
        super().__init__()
        self.label = label

    def _bar(self, desc: str, leave: bool, offset: int = 0, **kwargs: Any) -> Tqdm:
        return progress(
            desc=desc,
            unit="batch",
            leave=leave,
            enabled=not self.is_disabled,
            position=2 * self.process_position + offset,
            tqdm_class=Tqdm,
            **kwargs,
        )

    def init_sanity_tqdm(self) -> Tqdm:
        return self._bar(f"{self.label}: sanity check", leave=False)

    def init_train_tqdm(self) -> Tqdm:
        return self._bar(self.label, leave=True, smoothing=0)

    def init_validation_tqdm(self) -> Tqdm:
        has_main_bar = self.trainer.state.fn != "validate"  # as Lightning's: no training bar in validate()
        return self._bar(f"{self.label}: validation", leave=not has_main_bar, offset=int(has_main_bar))

    def init_predict_tqdm(self) -> Tqdm:
        return self._bar(f"{self.label}: prediction", leave=True, smoothing=0)

    # Lightning's own hooks, relabelled: they name "Epoch n" and "DataLoader 0" (there is one loader)
    def on_train_epoch_start(self, trainer: L.Trainer, *_: Any) -> None:
        if self._leave:
            self.train_progress_bar = self.init_train_tqdm()
        self.train_progress_bar.reset(total=convert_inf(self.total_train_batches))
        epoch = f"{self.label}, epoch {trainer.current_epoch + 1}/{trainer.max_epochs}"
        self.train_progress_bar.set_description(epoch, refresh=False)

    def on_validation_batch_start(
        self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any, batch_idx: int, dataloader_idx: int = 0
    ) -> None:
        if not self.has_dataloader_changed(dataloader_idx):
            return
        self.val_progress_bar.reset(total=convert_inf(self.total_val_batches_current_dataloader))
        what = "sanity check" if trainer.sanity_checking else "validation"
        self.val_progress_bar.set_description(f"{self.label}: {what}", refresh=False)
