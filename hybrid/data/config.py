"""Config of the data sources, horizon and splits (`conf/data/`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hybrid.core.validation import ConfigError, check_choice, check_range

SYNTHETIC_FAMILIES = ("straight", "curved", "intersection", "t_junction", "merge")


@dataclass
class SyntheticConfig:
    """Knobs of the embedded generator (`hybrid/data/synthetic/`)."""

    # relative weight of each map family in the mix; a family with weight 0 is never drawn
    families: dict[str, float] = field(
        default_factory=lambda: {"straight": 1.0, "curved": 1.0, "intersection": 2.0, "t_junction": 1.5, "merge": 1.5}
    )
    min_agents: int = 5
    max_agents: int = 40
    density: float = 1.0  # multiplier on the number of agents a map's lane length supports
    gap_scale: float = 1.0  # multiplier on every driver's IDM time headway and minimum gap (dense preset: 0.4)
    position_noise: float = 0.05  # std of the observation noise, metres
    dropout_probability: float = 0.15  # share of non-focal tracks that appear or vanish part-way

    def __post_init__(self) -> None:
        check_range("data.synthetic.min_agents", self.min_agents, 1)
        check_range("data.synthetic.max_agents", self.max_agents, self.min_agents, 256)
        check_range("data.synthetic.density", self.density, 0.0)
        check_range("data.synthetic.gap_scale", self.gap_scale, 0.05, 10.0)
        check_range("data.synthetic.position_noise", self.position_noise, 0.0, 5.0)
        check_range("data.synthetic.dropout_probability", self.dropout_probability, 0.0, 1.0)
        for name, weight in self.families.items():
            check_choice("data.synthetic.families", name, SYNTHETIC_FAMILIES)
            check_range(f"data.synthetic.families.{name}", weight, 0.0)
        if not any(w > 0 for w in self.families.values()):
            raise ConfigError("config key 'data.synthetic.families' needs at least one family with weight > 0")


@dataclass
class DataConfig:
    name: str = "synthetic"  # a source registered in hybrid.data.sources.SOURCES: synthetic | av1 | av2
    root: str | None = None  # directory of the real dataset (av1, av2)
    map_root: str | None = None  # av1: argoverse-api's map_files/ folder (None: map-free); av2 maps come per scenario
    map_radius: float = 50.0  # m, av1 maps: lanes around current positions, drivable area around tracks
    cache_dir: str = ".cache/data"
    num_observed: int = 20
    num_future: int = 30
    dt: float = 0.1
    num_train: int = 8000
    num_val: int = 1000
    num_test: int = 1000
    seed: int = 0  # fixes the generated scenes and the split, independently of the training seed
    skip_invalid: bool = False  # count and report bad files instead of failing on the first
    num_workers: int = 2
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)

    def __post_init__(self) -> None:
        check_range("data.map_radius", self.map_radius, 1.0, 500.0)
        check_range("data.num_observed", self.num_observed, 2, 200)
        check_range("data.num_future", self.num_future, 1, 200)
        check_range("data.dt", self.dt, 1e-3, 1.0)
        for split in ("train", "val", "test"):
            check_range(f"data.num_{split}", getattr(self, f"num_{split}"), 0)
        check_range("data.num_workers", self.num_workers, 0, 64)
