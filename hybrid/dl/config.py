"""Config of the heterogeneous graph Transformer (`conf/model/`) and its training (`trainer`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hybrid.validation import check_choice, check_range

HETEROGENEITY = ("none", "type_attr", "dir_attr_type_stack", "type_attr_dir_stack")


@dataclass
class ModelConfig:
    heterogeneity: str = "type_attr_dir_stack"  # the paper's Table 2 rows
    dim: int = 64
    num_heads: int = 8
    num_modes: int = 6
    local_radius: float = 50.0
    num_temporal_layers: int = 2
    num_local_layers: int = 1
    num_global_layers: int = 2
    dropout: float = 0.1
    key_steps: list[int] = field(default_factory=lambda: [10, 20, 30])  # future steps (1-based) of the key positions

    def __post_init__(self) -> None:
        check_choice("model.heterogeneity", self.heterogeneity, HETEROGENEITY)
        check_range("model.dim", self.dim, 8, 1024)
        if self.dim % self.num_heads:
            raise ValueError(f"config key 'model.num_heads' = {self.num_heads} must divide model.dim = {self.dim}")
        check_range("model.num_modes", self.num_modes, 1, 64)
        check_range("model.local_radius", self.local_radius, 1.0, 500.0)
        check_range("model.dropout", self.dropout, 0.0, 0.9)
        for step in self.key_steps:
            check_range("model.key_steps[*]", step, 1)


@dataclass
class TrainerConfig:
    max_epochs: int = 10
    batch_size: int = 32
    lr: float = 5e-4
    weight_decay: float = 1e-4
    accelerator: str = "cpu"
    devices: int = 1
    strategy: str = "auto"
    precision: str = "32-true"

    def __post_init__(self) -> None:
        check_range("trainer.max_epochs", self.max_epochs, 1)
        check_range("trainer.batch_size", self.batch_size, 1)
        check_range("trainer.lr", self.lr, 0.0, 1.0)
