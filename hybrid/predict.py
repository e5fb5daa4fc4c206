"""`python -m hybrid.predict`: a leaderboard file of the test split, from one row, logged to MLflow.

    python -m hybrid.predict row=cv data=av1 data.root=DIR predict.output=FILE.h5

predicts the `test` (AV1: `test_obs`) folder when DIR has split folders, otherwise every sequence
or scenario under DIR. The rows `dl`, `dl_ensemble` and `hybrid` predict with trained stages: the
ones this config's hash finds in `work_dir` (as `hybrid.train` caches them), or the artifacts of the
MLflow run `predict.run_id`. The file is written atomically, then logged with a manifest of what it
holds to a `predict` run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shlex
from collections.abc import Callable
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from mlflow.exceptions import MlflowException
from mlflow.utils.mlflow_tags import MLFLOW_SOURCE_NAME
from omegaconf import DictConfig, OmegaConf

from hybrid.config import Config, register_configs, to_config
from hybrid.core.errors import UserError, exit_on_user_error
from hybrid.core.prediction import Prediction
from hybrid.core.registry import Registry
from hybrid.core.validation import ConfigError
from hybrid.data.scene import Scene
from hybrid.data.sources import load_prediction_scenes
from hybrid.dl.ensemble import DLEnsemble
from hybrid.dl.predictor import DLPredictor
from hybrid.ensemble_rows import member_artifact_dir, member_checkpoint, member_seeds
from hybrid.eval.baselines import ConstantVelocityPredictor, LaneFollowingPredictor
from hybrid.eval.submission import check_leaderboard, write_leaderboard_file
from hybrid.rl.rollout import RLPredictor
from hybrid.runtime import configure_threads
from hybrid.stages import dl_output_dir, rl_output_dir
from hybrid.tracking.callbacks import PARENT_RUN_ENV
from hybrid.tracking.runs import Tracker, run_name, tracking_uri

register_configs()

CONFIG_ARTIFACT = "config.yaml"  # what every row run logs beside its trained stages
SOURCE = {MLFLOW_SOURCE_NAME: "python -m hybrid.predict"}  # the runs table's Source (Tracker writes hybrid.train's)


class MissingTrainedStage(UserError, FileNotFoundError):
    """A learned row has no trained stage to predict with; the message says which command trains it."""

    exit_code = 7
    hint = "train the stage with the hybrid.train command named above, or pass predict.run_id=<MLflow run id>"


@dataclasses.dataclass(frozen=True)
class TrainedStage:
    """The trained predictors a learned row predicts with, and where they came from."""

    dl: DLPredictor
    rl: RLPredictor | None  # the hybrid row's policy
    origin: dict[str, str]  # for the manifest: the source run, or the stage directories (config hashes)
    dl_members: tuple[DLPredictor, ...] = ()  # the dl_ensemble row's DL stages at its other seeds


@dataclasses.dataclass(frozen=True)
class PredictorRow:
    """How a row predicts a test set: the trained stages it reads and the call that predicts with them.

    :param stages: the trained stages it needs, from "dl", "dl_members" and "rl" (none for a heuristic)
    :param predict: (config, trained stages or None, scenes) -> the K futures of every agent
    """

    stages: tuple[str, ...]
    predict: Callable[[Config, TrainedStage | None, list[Scene]], Prediction]


# the rows `hybrid.predict` can predict with: a subset of `hybrid.stages.ROWS` (a new one is one more entry)
PREDICTOR_ROWS: Registry[PredictorRow] = Registry("row")
PREDICTOR_ROWS.register("cv")(
    PredictorRow((), lambda config, _, scenes: ConstantVelocityPredictor(config.model.num_modes).predict(scenes))
)
PREDICTOR_ROWS.register("lane_follow")(
    PredictorRow((), lambda config, _, scenes: LaneFollowingPredictor(config.model.num_modes).predict(scenes))
)
PREDICTOR_ROWS.register("dl")(PredictorRow(("dl",), lambda _, stage, scenes: stage.dl.predict(scenes)))
PREDICTOR_ROWS.register("dl_ensemble")(
    PredictorRow(
        ("dl", "dl_members"), lambda _, stage, scenes: DLEnsemble([stage.dl, *stage.dl_members]).predict(scenes)
    )
)
PREDICTOR_ROWS.register("hybrid")(
    PredictorRow(("dl", "rl"), lambda _, stage, scenes: stage.rl.predict(scenes, stage.dl.key_positions(scenes)[0]))
)


def predictor_row(config: Config, selected: str | None = None) -> str:
    """The one row to predict with: the `row=<row>` the command selected (its yaml may score reference rows
    beside it, as `row=dl_ensemble` does `dl` and `cv`), else the single row of `stage.rows`."""
    rows = config.stage.rows
    if selected in rows and selected in PREDICTOR_ROWS.names():
        return selected
    if len(rows) == 1 and rows[0] in PREDICTOR_ROWS.names():
        return rows[0]
    raise ConfigError(
        f"config key 'stage.rows' = {rows}: hybrid.predict predicts with one row; "
        f"pass row={'|'.join(PREDICTOR_ROWS.names())}"
    )


def train_command(task_overrides: list[str]) -> str:
    """The `hybrid.train` command that trains the stage this predict command looks for (same overrides)."""
    kept = [o for o in task_overrides if not o.lstrip("+~").startswith("predict.")]
    return shlex.join(["python", "-m", "hybrid.train", *kept])


@dataclasses.dataclass(frozen=True)
class StageFile:
    """One trained stage a row reads: where `hybrid.train` keeps it for a config, and where a row run logs it."""

    label: str  # for messages: "DL", "DL (seed 100)", "RL"
    local: Path
    artifact: str


def stage_files(config: Config, row: str) -> dict[str, StageFile]:
    """The trained stages `row` reads under `config`, by manifest key (`dl_stage`, `dl_stage_seed<N>`, `rl_stage`)."""
    stages = PREDICTOR_ROWS[row].stages
    files = {}
    if "dl" in stages:
        files["dl_stage"] = StageFile("DL", dl_output_dir(config) / "best.ckpt", "dl/best.ckpt")
    if "dl_members" in stages:  # as hybrid.ensemble_rows trains and logs them
        for seed in member_seeds(config.seed)[1:]:
            local = member_checkpoint(config, seed)
            artifact = f"{member_artifact_dir(seed)}/{local.name}"
            files[f"dl_stage_seed{seed}"] = StageFile(f"DL (seed {seed})", local, artifact)
    if "rl" in stages:
        files["rl_stage"] = StageFile("RL", rl_output_dir(config) / "policy.zip", "rl/policy.zip")
    return files


def trained_stage(config: Config, row: str, command: str, tracker: Tracker) -> TrainedStage:
    """The row's trained stages: from `predict.run_id`, else the ones of this config's hash."""
    if config.predict.run_id:
        trained, paths = _stage_of_run(config, row, tracker)
        origin = {"source_run_id": config.predict.run_id}
    else:
        trained, paths = config, {}
        for key, stage in stage_files(config, row).items():
            if not stage.local.exists():
                raise MissingTrainedStage(
                    f"row {row}: no trained {stage.label} stage for this config at {stage.local} "
                    f"(work_dir={config.work_dir!r}, keyed by the config hash). Train it with `{command}`, or pass "
                    "predict.run_id=<MLflow run id> of a run that trained it"
                )
            paths[key] = stage.local
        origin = {key: str(path.parent) for key, path in paths.items()}
    policy = None
    if "rl_stage" in paths:
        policy = RLPredictor(
            paths["rl_stage"],
            trained.policy,
            trained.env,
            trained.reward,
            trained.rl,
            seed=trained.seed,
            tracker_cfg=trained.tracker,
        )
    members = tuple(DLPredictor.from_checkpoint(path) for key, path in paths.items() if key.startswith("dl_stage_"))
    return TrainedStage(DLPredictor.from_checkpoint(paths["dl_stage"]), policy, origin, members)


def _stage_of_run(config: Config, row: str, tracker: Tracker) -> tuple[Config, dict[str, Path]]:
    """The config the run logged (its seed names the ensemble's members, the RL stage's env and reward), and
    its trained stages, downloaded."""
    run_id = config.predict.run_id
    destination = Path(config.work_dir) / "predict" / run_id

    def download(artifact: str, folder: str, files: dict[str, StageFile]) -> Path:
        """Into a folder of its own: MLflow writes `dl/best.ckpt` and `dl_seed100/best.ckpt` as `best.ckpt`."""
        (destination / folder).mkdir(parents=True, exist_ok=True)
        try:
            return Path(tracker.client.download_artifacts(run_id, artifact, str(destination / folder)))
        except (MlflowException, OSError) as error:
            wanted = " and ".join(stage.artifact for stage in files.values())
            raise MissingTrainedStage(
                f"config key 'predict.run_id' = {run_id!r}: no artifact {artifact} in that run at {tracker.uri} "
                f"(row {row} predicts with {wanted}, logged by a {row} run): {error}"
            ) from None

    logged = OmegaConf.load(download(CONFIG_ARTIFACT, "config", stage_files(config, row)))
    trained = to_config(OmegaConf.merge(OmegaConf.structured(Config), logged))
    files = stage_files(trained, row)
    return trained, {key: download(stage.artifact, key, files) for key, stage in files.items()}


def predict(config: Config, row: str, stage: TrainedStage | None, scenes: list[Scene]) -> Prediction:
    """The row's K futures of every agent observed at the current step, in the world frame."""
    return PREDICTOR_ROWS[row].predict(config, stage, scenes)


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_predict_config(config: Config, selected: str | None = None) -> str:
    """The row to predict with (`selected`: the command's `row=`), once the config can give a valid leaderboard
    file (before any work)."""
    row = predictor_row(config, selected)
    data = config.data
    check_leaderboard(data.name, config.predict.output, config.model.num_modes, data.num_future, "model.num_modes")
    return row


def run_predict(config: Config, row: str, config_yaml: str, task_overrides: list[str], tracker: Tracker) -> dict:
    """Predict, write the file, log it and its manifest to a `predict` run; returns the manifest."""
    output = Path(config.predict.output)
    tags = {"stage": "predict", "predicted_row": row, "data": config.data.name, "profile": config.profile_name}
    with tracker.row_run("predict", config.seed, tags, dataclasses.asdict(config), config_yaml) as run:
        run.set_tags(SOURCE)
        if tracker.owns_parent:
            tracker.parent.set_tags(SOURCE)
        stage, num_modes = None, config.model.num_modes
        if PREDICTOR_ROWS[row].stages:
            stage = trained_stage(config, row, train_command(task_overrides), tracker)
            num_modes = stage.dl.model_cfg.num_modes
            modes_key = f"model.num_modes of the trained DL stage ({stage.origin})"
            check_leaderboard(config.data.name, str(output), num_modes, config.data.num_future, modes_key)
            run.set_tags(stage.origin)
        scenes, skipped = load_prediction_scenes(config.data)
        contents = write_leaderboard_file(output, config.data.name, predict(config, row, stage, scenes), scenes)
        manifest = {
            "row": row,
            "data": config.data.name,
            "root": str(Path(config.data.root).resolve()),
            "output": str(output.resolve()),
            "sha256": file_sha256(output),
            "num_modes": num_modes,
            "num_future": config.data.num_future,
            "trained_stage": stage.origin if stage else None,
            "skipped": skipped.to_dict(),
            **contents,
        }
        run.log_artifact(output, "predict")
        run.log_dict(manifest, "predict/manifest.json")
        run.log_metrics({"predict_count": float(contents["count"]), "data_skipped_files": float(len(skipped))})
        manifest["run_id"] = run.run_id
    return manifest


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
@exit_on_user_error("hybrid.predict")
def main(cfg: DictConfig) -> None:
    config = to_config(cfg)  # bad values fail here, naming the key, before any work starts
    hydra_cfg = HydraConfig.get()
    row = check_predict_config(config, hydra_cfg.runtime.choices.get("row"))
    configure_threads(config.num_threads)  # the one place the process's thread count is set
    tracker = Tracker(
        tracking_uri(config.tracking.uri),
        config.tracking.experiment,
        os.environ.get(PARENT_RUN_ENV),
        run_name("predict-stage", config.seed),
        {"stage": "predict", "profile": config.profile_name, "seed": str(config.seed)},
    )
    try:
        manifest = run_predict(config, row, OmegaConf.to_yaml(cfg), list(hydra_cfg.overrides.task), tracker)
    except BaseException as error:
        tracker.fail(error)
        raise
    tracker.close()
    print(
        f"wrote {manifest['output']}: {manifest['count']} {config.data.name} scenes predicted by row {manifest['row']} "
        f"(K={manifest['num_modes']}, {manifest['num_future']} steps); MLflow run {manifest['run_id']}"
    )


if __name__ == "__main__":
    main()
