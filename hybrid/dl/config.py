"""Config of the heterogeneous graph Transformer (`conf/model/`) and its training (`trainer`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hybrid.core.validation import ConfigError, check_choice, check_range
from hybrid.dl.local_encoder import GROUPINGS, NO_GROUPING

WINNER_CRITERIA = ("endpoint", "ade")
MODE_TARGETS = ("soft", "hard")


@dataclass
class ModelConfig:
    # the local graph's heterogeneity (Table 2), two independent groupings of hybrid.dl.local_encoder.GROUPINGS
    # (type: Lane/Agent, dir: L/R/F/B) or none: the one-hot appended to every source, and the classes the
    # attention blocks are stacked per (the paper's: type, dir)
    attribute: str = "type"
    stack: str = "dir"
    dim: int = 64
    num_heads: int = 8
    num_modes: int = 6
    local_radius: float = 50.0
    num_temporal_layers: int = 2
    num_local_layers: int = 1
    num_global_layers: int = 2
    dropout: float = 0.1
    key_steps: list[int] = field(default_factory=lambda: [10, 20, 30])  # future steps (1-based) of the key positions
    num_observed: int = 20  # history steps the temporal encoder has positions for (data.num_observed)
    num_future: int = 30  # steps the decoder predicts (data.num_future)
    max_agent_neighbors: int = 32  # nearest agents per centre in the local graph (cost stays linear in A)
    max_lane_neighbors: int = 96  # nearest lane segments per centre in the local graph
    min_scale: float = 1e-3  # floor of the Laplace scale, keeps the NLL finite
    calibration_lane_distance: float = 3.0  # m, a key position farther than this from every centerline is moved
    calibration_heading_tolerance: float = 60.0  # degrees, a lane counts when its direction is this close

    def __post_init__(self) -> None:
        for key in ("attribute", "stack"):
            check_choice(f"model.{key}", getattr(self, key), (NO_GROUPING, *GROUPINGS.names()))
        check_range("model.dim", self.dim, 8, 1024)
        check_range("model.num_heads", self.num_heads, 1, self.dim)
        if self.dim % self.num_heads:
            raise ConfigError(f"config key 'model.num_heads' = {self.num_heads} must divide model.dim = {self.dim}")
        check_range("model.num_modes", self.num_modes, 1, 64)
        check_range("model.local_radius", self.local_radius, 1.0, 500.0)
        check_range("model.num_temporal_layers", self.num_temporal_layers, 1, 16)
        check_range("model.num_local_layers", self.num_local_layers, 1, 16)
        check_range("model.num_global_layers", self.num_global_layers, 0, 16)
        check_range("model.dropout", self.dropout, 0.0, 0.9)
        check_range("model.num_observed", self.num_observed, 2, 200)
        check_range("model.num_future", self.num_future, 1, 200)
        if not self.key_steps:
            raise ConfigError("config key 'model.key_steps' needs at least one future step")
        for step in self.key_steps:
            check_range("model.key_steps[*]", step, 1, self.num_future)
        check_range("model.max_agent_neighbors", self.max_agent_neighbors, 1, 1024)
        check_range("model.max_lane_neighbors", self.max_lane_neighbors, 1, 4096)
        check_range("model.min_scale", self.min_scale, 1e-6, 1.0)
        check_range("model.calibration_lane_distance", self.calibration_lane_distance, 0.0)
        check_range("model.calibration_heading_tolerance", self.calibration_heading_tolerance, 0.0, 180.0)

    @property
    def heterogeneity(self) -> str:
        """The combination's Table 2 name: `<attribute>_attr`, `<stack>_stack`, both joined, or `none`."""
        parts = [f"{self.attribute}_attr"] * (self.attribute != NO_GROUPING)
        parts += [f"{self.stack}_stack"] * (self.stack != NO_GROUPING)
        return "_".join(parts) or NO_GROUPING


@dataclass
class TrainerConfig:
    max_epochs: int = 10
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup_fraction: float = 0.05  # share of the optimizer steps with a linear warm-up before the cosine decay
    winner_criterion: str = "endpoint"  # best mode for the WTA regression: "endpoint" (FDE) or "ade"
    mode_target: str = "soft"  # mode classification target: HiVT's soft target or the hard winner
    miss_threshold: float = 2.0  # m, for val_MR: eval.miss_threshold, referenced by conf/config.yaml
    accelerator: str = "cpu"
    devices: int = 1
    strategy: str = "auto"
    precision: str = "32-true"
    log_every_n_steps: int = 50
    cache_graphs: bool = True  # featurise every scene once before the first epoch (identical batches, less work)
    graph_cache_mib: float = 2048.0  # a split whose features would exceed this is featurised every epoch instead

    def __post_init__(self) -> None:
        check_range("trainer.max_epochs", self.max_epochs, 1)
        check_range("trainer.batch_size", self.batch_size, 1)
        check_range("trainer.lr", self.lr, 0.0, 1.0)
        check_range("trainer.weight_decay", self.weight_decay, 0.0, 1.0)
        check_range("trainer.warmup_fraction", self.warmup_fraction, 0.0, 0.5)
        check_choice("trainer.winner_criterion", self.winner_criterion, WINNER_CRITERIA)
        check_choice("trainer.mode_target", self.mode_target, MODE_TARGETS)
        check_range("trainer.miss_threshold", self.miss_threshold, 0.0)
        check_range("trainer.devices", self.devices, 1)
        check_range("trainer.log_every_n_steps", self.log_every_n_steps, 1)
        check_range("trainer.graph_cache_mib", self.graph_cache_mib, 0.0)
