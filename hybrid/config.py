"""The root structured config: one dataclass per `conf/` group, validated before any work starts."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from hybrid.core.validation import ConfigError, check_choice, check_range
from hybrid.data.config import DataConfig
from hybrid.data.sources import check_source
from hybrid.dl.config import ModelConfig, TrainerConfig
from hybrid.eval.config import EvalConfig
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.policy import POLICIES
from hybrid.rl.reward import check_weights

STAGES = ("baseline", "dl", "rl", "hybrid")


@dataclass
class StageConfig:
    name: str = "baseline"
    rows: list[str] = field(default_factory=lambda: ["cv", "lane_follow"])  # predictors evaluated, one run each

    def __post_init__(self) -> None:
        check_choice("stage.name", self.name, STAGES)  # the rows are checked by `to_config`


@dataclass
class TrackingConfig:
    uri: str | None = None  # None: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db in the working directory
    experiment: str = "hybrid"  # one experiment per ablation or table
    ablation: str | None = None  # tag of every run of a table's sweep
    rerun_scenes: int = 8
    skip_finished: bool = True  # a row whose finished run (same config, data and code closure) exists is not rerun

    def __post_init__(self) -> None:
        check_range("tracking.rerun_scenes", self.rerun_scenes, 0, 1000)


@dataclass
class PredictConfig:
    """`python -m hybrid.predict`: where the leaderboard file goes and which trained stage predicts."""

    output: str | None = None  # the file to write: .h5 for data=av1, .parquet for data=av2
    run_id: str | None = None  # an MLflow run whose trained stage predicts; None: the stage of this config's hash


@dataclass
class Config:
    seed: int = 0
    profile_name: str = "default"  # set by conf/profile/*
    row_name: str | None = None  # set by conf/row/*: the table row this job produces
    work_dir: str = ".cache/stages"  # stage outputs, keyed by the hash of the config they depend on
    num_threads: int = 2
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    stage: StageConfig = field(default_factory=StageConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    predict: PredictConfig = field(default_factory=PredictConfig)

    def __post_init__(self) -> None:
        check_range("seed", self.seed, 0, 2**31 - 1)
        check_range("num_threads", self.num_threads, 1, 256)
        # one fact each, referenced from conf/config.yaml: an override of the referencing key alone fails here
        if self.trainer.miss_threshold != self.eval.miss_threshold:
            raise ConfigError(
                f"config key 'trainer.miss_threshold' = {self.trainer.miss_threshold} must equal eval.miss_threshold "
                f"= {self.eval.miss_threshold} (the DL stage's val_MR is the evaluation's MR): set eval.miss_threshold"
            )
        if self.stage.name == "hybrid" and self.rl.key_steps != self.model.key_steps:
            raise ConfigError(
                f"config key 'rl.key_steps' = {self.rl.key_steps} must equal model.key_steps = {self.model.key_steps} "
                "in stage=hybrid (the RL stage drives to the DL stage's key positions): set model.key_steps"
            )


def register_configs() -> None:
    ConfigStore.instance().store(name="base_config", node=Config)
    OmegaConf.register_new_resolver("pid", os.getpid, replace=True, use_cache=True)  # names the Hydra output folder


def to_config(cfg: DictConfig) -> Config:
    """Resolve and validate: range and choice errors surface here, naming the key. The data source, the policy
    and the reward terms are checked against their registries here, above the modules that define them (a
    dataclass that checked its own registry would import a module that imports it); `stage.rows` is checked
    by `hybrid.stages.check_rows`, whose module imports this one."""
    config: Config = OmegaConf.to_object(cfg)  # type: ignore[assignment]
    check_source(config.data)
    POLICIES.check(config.policy.name)
    check_weights(config.reward)
    return config
