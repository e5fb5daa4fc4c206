"""The stages composed in one place: data → DL → key positions → RL → predictions → metrics → runs.

Each stage output (DL checkpoint, key positions, RL model) lives under `work_dir/<stage>/<hash>/`,
where the hash covers exactly the config the output depends on; a matching output is reused.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hybrid.config import Config
from hybrid.core.errors import UserError
from hybrid.core.files import atomic_write, file_lock
from hybrid.core.hashing import code_hash, config_hash, module_path
from hybrid.core.prediction import KeyPositions, Prediction
from hybrid.core.registry import Registry
from hybrid.core.validation import ConfigError
from hybrid.data.describe import card_files, ensure_card
from hybrid.data.scene import Scene
from hybrid.data.sources import LoadedData, load_splits
from hybrid.eval.baselines import ConstantVelocityPredictor, LaneFollowingPredictor, SplinePredictor
from hybrid.eval.evaluate import evaluate, evaluate_scenes
from hybrid.eval.figures import draw_dl_vs_hybrid
from hybrid.eval.metrics import goal_reach_rate
from hybrid.rl.config import EnvConfig
from hybrid.rl.policy import POLICIES
from hybrid.rl.reward import total_reward
from hybrid.rl.rollout import RLPredictor, TrackerPredictor
from hybrid.tracking.recording import RecordedRollout, pick_scenes, record
from hybrid.tracking.runs import Run, Tracker, dataset_input, run_name

log = logging.getLogger(__name__)

Results = dict[str, dict[str, float]]
# rows that read nothing of the job's model, policy or reward: one run per sweep and seed serves every job
# (the tracker reads the env, but always the kinematic one: see StageRunner._tracker_env)
REFERENCE_ROWS = ("cv", "lane_follow", "spline", "tracker")
PER_SCENE_DIR = "per_scene"  # artifact folder of the per-scene tables (`hybrid.eval.evaluate.evaluate_scenes`)


class NonFiniteResult(UserError):
    """A predictor produced NaN or infinite positions or metrics: the row fails rather than log them."""

    exit_code = 5
    hint = "a trained stage diverged or the data holds extreme values: lower trainer.lr or check the input files"


# what each stage's outputs are built by: their import closures key the outputs (hybrid/core/hashing.py)
DL_STAGE_MODULES = ("hybrid.dl.train", "hybrid.dl.predictor")
RL_STAGE_MODULES = ("hybrid.rl.ppo", "hybrid.rl.rollout")
# what every row runs besides this module: the splits, the dataset card, the metrics and the run logging
SCORING_MODULES = ("hybrid.data.sources", "hybrid.data.describe", "hybrid.eval.evaluate", "hybrid.tracking.runs")
# what the rows run on top of SCORING_MODULES, by part (a row names its parts where it is registered)
BASELINE_MODULES = ("hybrid.eval.baselines",)
DL_ROW_MODULES = (*DL_STAGE_MODULES, "hybrid.tracking.lightning")  # the DL stage, trained or found
TRACKER_MODULES = ("hybrid.rl.rollout", "hybrid.rl.subscene")  # the bicycle model, the tracker, the sub-scenes
RL_ROW_MODULES = (*RL_STAGE_MODULES, "hybrid.rl.subscene", "hybrid.tracking.recording")  # PPO, its rollouts
RL_TRAINING_LOG = "training_log.json"  # beside policy.zip: the metrics its training logged, replayed on reuse
KEY_LENGTH = 16  # hex digits of a stage output's folder name and of a row's config hash


def row_code_hash(kind: str) -> str:
    """The code part of a row's key: this module's own source and that of every module the row `kind` can
    run (`SCORING_MODULES` and its own, with their imports), so an edit to one stage recomputes the rows that
    run it and no other, and an edit to reports, predict or docs none."""
    own = module_path(__name__).read_bytes().decode()
    return config_hash(own, code_hash(*SCORING_MODULES, *ROW_MODULES[kind]))[:KEY_LENGTH]


def dl_output_dir(cfg: Config) -> Path:
    key = config_hash(cfg.data, cfg.model, cfg.trainer, cfg.seed, code_hash(*DL_STAGE_MODULES))
    return Path(cfg.work_dir) / "dl" / key[:KEY_LENGTH]


def rl_output_dir(cfg: Config) -> Path:
    tracker = cfg.tracker if cfg.policy.action == "residual" else None  # the residual action trains on the tracker
    key = config_hash(
        cfg.data, cfg.policy, cfg.env, cfg.reward, cfg.rl, tracker, cfg.seed, code_hash(*RL_STAGE_MODULES)
    )
    return Path(cfg.work_dir) / "rl" / key[:KEY_LENGTH]


# the rows `stage.rows` may name, each a StageRunner method that runs and logs it (a new row is one more method),
# and the modules each runs besides this one and SCORING_MODULES: they key its finished runs (`row_code_hash`)
ROWS: Registry[Callable[[StageRunner], None]] = Registry("stage.rows[*]")
ROW_MODULES: dict[str, tuple[str, ...]] = {}


def register_row(kind: str, *modules: str) -> Callable[[Callable[[StageRunner], None]], Callable[[StageRunner], None]]:
    """Register a row method under `kind`, with the project modules it calls into (`ROW_MODULES`)."""

    def register(method: Callable[[StageRunner], None]) -> Callable[[StageRunner], None]:
        ROW_MODULES[kind] = modules
        return ROWS.register(kind)(method)

    return register


def check_rows(cfg: Config) -> None:
    """Every `stage.rows` entry is a registered row: checked before a stage loads anything (not in `to_config`,
    whose module this one imports)."""
    for row in cfg.stage.rows:
        ROWS.check(row)


class StageRunner:
    """Runs the rows of one job's stage, logging each row as its own child run."""

    def __init__(self, cfg: Config, config_yaml: str, tracker: Tracker) -> None:
        check_rows(cfg)
        self.cfg = cfg
        self.config_yaml = config_yaml
        self.tracker = tracker
        self.work_dir = Path(cfg.work_dir)
        self.data: LoadedData = load_splits(cfg.data)
        ensure_card(self.data)
        self.val: list[Scene] = self.data.splits["val"]
        if not self.val:
            where = f"data.root={cfg.data.root} holds no val scenes" if cfg.data.root else "it was asked for 0 scenes"
            raise ConfigError(
                f"config key 'data.num_val' = {cfg.data.num_val}: the val split of data={cfg.data.name} is empty "
                f"({where}), so there is nothing to evaluate"
            )
        # test_* metrics need futures: a leaderboard test set (AV1 test_obs, AV2 test) has none, so it is not scored
        test = self.data.splits["test"]
        self.test: list[Scene] = test if any((s.agents.focal & s.agents.valid[:, -1]).any() for s in test) else []
        if test and not self.test:
            log.info("test split: %d scenes without ground-truth futures; no test_* metrics", len(test))
        self.results: Results = {}
        self._dl = None  # the DL predictor, once a row has trained or loaded it
        self.job_config = dataclasses.asdict(cfg)
        self.job_config.pop("tracking")
        # the keys of the row being run (`_key_row`)
        self.code_hash = self.config_hash = ""
        self.reference_hash: str | None = None  # of the reference row being run, None for any other row

    # ---- rows -------------------------------------------------------------------------------
    def run(self) -> Results:
        """Each row of the stage, skipping rows whose finished run (same config hash) is already in MLflow,
        and reference rows that another job of this sweep already ran on the same data and seed."""
        for kind in self.cfg.stage.rows:
            name = self._row_name(kind)
            self._key_row(kind)
            key = self.reference_hash or self.config_hash
            # a command, or a job of this sweep, started beside this one for the same row waits here, then skips it
            with file_lock(self.work_dir / "locks" / f"{name.replace('/', '_')}-{key}.lock"):
                finished = self._finished_row(name)
                if finished is not None:
                    log.info("row %s: a finished run with the same config exists; skipping", name)
                    self.results[name] = finished
                    continue
                ROWS[kind](self)
        return self.results

    def _finished_row(self, name: str) -> dict[str, float] | None:
        """The metrics of this row's finished run: the same job config anywhere in the experiment (with
        skip_finished), or, for a reference row, the same reference hash (in this sweep only, without it)."""
        skip = self.cfg.tracking.skip_finished
        finished = self.tracker.finished_row(name, "config_hash", self.config_hash) if skip else None
        if finished is None and self.reference_hash is not None:
            finished = self.tracker.finished_row(name, "reference_hash", self.reference_hash, this_parent_only=not skip)
        return finished

    def _key_row(self, kind: str) -> None:
        """The keys of the row `kind`: its code, the job's config (without tracking) with the data's manifest,
        and for a reference row the narrower reference hash."""
        self.code_hash = row_code_hash(kind)
        self.config_hash = config_hash(self.job_config, self.code_hash, self.data.manifest_hash)[:KEY_LENGTH]
        self.reference_hash = self._reference_hash(kind)

    def _reference_hash(self, kind: str) -> str | None:
        """A reference row's hash covers only what it reads (data, seed, evaluation, its own settings) and
        the stage, so the jobs of a sweep that differ elsewhere find the one run of it, while a job of
        another stage logs its own; None for a row that reads the job's model, policy or reward."""
        cfg = self.cfg
        common = (kind, cfg.stage.name, cfg.data, cfg.eval, cfg.seed, self.code_hash, self.data.manifest_hash)
        if kind in ("cv", "lane_follow"):
            return config_hash(*common, cfg.model.num_modes)[:KEY_LENGTH]
        if kind == "spline":
            return config_hash(*common, cfg.rl.key_steps)[:KEY_LENGTH]
        if kind == "tracker":  # the env's bicycle model and bounds, the sub-scene settings, the tracker's own
            rl = cfg.rl
            subscenes = (rl.key_steps, rl.interaction_radius, rl.lane_radius, rl.lane_heading_tolerance)
            return config_hash(*common, self._tracker_env(), cfg.tracker, subscenes)[:KEY_LENGTH]
        return None

    def _row_name(self, kind: str) -> str:
        if kind == "dl":
            return self._dl_row_name()
        if kind == "rl":
            return self._rl_row_name()
        if kind == "hybrid":
            return self._hybrid_row_name()
        return kind

    @register_row("cv", *BASELINE_MODULES)
    def _row_cv(self) -> None:
        with self._row_run("cv") as run:
            predictor = ConstantVelocityPredictor(num_modes=self.cfg.model.num_modes)
            for split, scenes in self._scored_splits():
                self._evaluate(run, "cv", predictor.predict(scenes), split=split)

    @register_row("lane_follow", *BASELINE_MODULES)
    def _row_lane_follow(self) -> None:
        with self._row_run("lane_follow") as run:
            predictor = LaneFollowingPredictor(num_modes=self.cfg.model.num_modes)
            for split, scenes in self._scored_splits():
                self._evaluate(run, "lane_follow", predictor.predict(scenes), split=split)

    @register_row("dl", *DL_ROW_MODULES)
    def _row_dl(self) -> None:
        row = self._dl_row_name()
        with self._row_run(row) as run:
            predictor = self._dl_predictor(run)
            self._evaluate(run, row, predictor.predict(self.val))
            self._key_positions(predictor, run)
            if self.test:
                self._key_positions(predictor, run, "test")
                self._evaluate(run, row, predictor.predict(self.test), split="test")

    @register_row("dl_spline", *DL_ROW_MODULES, *BASELINE_MODULES)
    def _row_dl_spline(self) -> None:
        self._dl_keys_spline("dl_spline", calibrated=True)

    @register_row("dl_nocalib_spline", *DL_ROW_MODULES, *BASELINE_MODULES)
    def _row_dl_nocalib_spline(self) -> None:
        self._dl_keys_spline("dl_nocalib_spline", calibrated=False)

    def _dl_keys_spline(self, row: str, calibrated: bool) -> None:
        """The DL key positions, calibrated or raw, joined by the spline: the pair isolates the calibration."""
        with self._row_run(row) as run:
            predictor = self._dl_predictor(run)
            for split, scenes in self._scored_splits():
                keys = self._key_positions(predictor, run, split)
                prediction = SplinePredictor(keys, calibrated=calibrated).predict(scenes)
                self._evaluate(run, row, prediction, split=split)

    @register_row("dl_tracker", *DL_ROW_MODULES, *TRACKER_MODULES)
    def _row_dl_tracker(self) -> None:
        with self._row_run("dl_tracker") as run:
            predictor = self._dl_predictor(run)
            for split, scenes in self._scored_splits():
                keys = self._key_positions(predictor, run, split)
                label = f"tracker rollouts {run_name('dl_tracker', self.cfg.seed)}, {split}"
                rollout = self._tracker().rollout(scenes, keys, label)
                extra = {f"{split}_goal_reach_rate": self._goal_reach(rollout.trajectories, keys)}
                self._evaluate(run, "dl_tracker", rollout.prediction(), extra, split=split)

    @register_row("tracker", *TRACKER_MODULES)
    def _row_tracker(self) -> None:
        with self._row_run("tracker") as run:
            keys = self._ground_truth_keys()
            rollout = self._tracker().rollout(self.val, keys, f"tracker rollouts {run_name('tracker', self.cfg.seed)}")
            extra = {"val_goal_reach_rate": self._goal_reach(rollout.trajectories, keys)}
            self._evaluate(run, "tracker", rollout.prediction(), extra)

    def _scored_splits(self) -> list[tuple[str, list[Scene]]]:
        """val, and test where its scenes have futures: the splits a row that reads no RL policy is scored on."""
        return [("val", self.val)] + ([("test", self.test)] if self.test else [])

    def _tracker_env(self) -> EnvConfig:
        """The tracker drives the bicycle model whatever the job's env: a point-mass job takes the bicycle's
        default bounds (those of conf/env/kinematic.yaml), so in a Table 3 sweep the point-mass jobs share the
        kinematic jobs' one tracker run."""
        env = self.cfg.env
        if env.kinematics:
            return env
        bicycle = EnvConfig()
        bounds = ("wheelbase", "max_steer", "max_steer_increment", "max_speed_increment")
        return dataclasses.replace(env, kinematics=True, **{name: getattr(bicycle, name) for name in bounds})

    def _tracker(self) -> TrackerPredictor:
        cfg = self.cfg
        return TrackerPredictor(cfg.tracker, self._tracker_env(), cfg.reward, cfg.rl)

    @register_row("rl", *RL_ROW_MODULES)
    def _row_rl(self) -> None:
        row = self._rl_row_name()
        with self._row_run(row) as run:
            keys = self._ground_truth_keys()
            cfg = self.cfg
            untrained = RLPredictor.untrained(
                cfg.policy, cfg.env, cfg.reward, cfg.rl, seed=cfg.seed, tracker_cfg=cfg.tracker
            )
            subset = self.val[: cfg.rl.untrained_eval_scenes]  # the split's own order: the same for every row and seed
            first = untrained.rollout(subset, self._ground_truth_keys(subset), f"RL rollouts {row}, untrained")
            initial = self._evaluate_split(
                run, "val_untrained", first.prediction(), f"evaluation {row}, untrained", scenes=subset
            )
            rollout = self._rl_predictor(run, row).rollout(self.val, keys, f"RL rollouts {row}, trained")
            extra = {f"val_untrained_{k}": v for k, v in initial.items()}
            extra["val_goal_reach_rate"] = self._goal_reach(rollout.trajectories, keys)
            extra["val_subscene_pairs_together"] = rollout.share_pairs_together
            self._evaluate(run, row, rollout.prediction(), extra)
            self._record(run, keys, rollout, dl_prediction=None)

    @register_row("spline", *BASELINE_MODULES, "hybrid.rl.subscene")
    def _row_spline(self) -> None:
        with self._row_run("spline") as run:
            keys = self._ground_truth_keys()
            prediction = SplinePredictor(keys).predict(self.val)
            extra = {"val_goal_reach_rate": self._goal_reach(prediction.trajectories, keys)}
            self._evaluate(run, "spline", prediction, extra)

    @register_row("hybrid", *DL_ROW_MODULES, *RL_ROW_MODULES, "hybrid.eval.figures")
    def _row_hybrid(self) -> None:
        row = self._hybrid_row_name()
        with self._row_run(row) as run:
            dl = self._dl_predictor(run)
            keys = self._key_positions(dl, run)
            rl = self._rl_predictor(run, row)
            rollout = rl.rollout(self.val, keys, f"RL rollouts {row}")
            prediction = rollout.prediction()
            extra = {
                "val_goal_reach_rate": self._goal_reach(rollout.trajectories, keys),
                "val_subscene_pairs_together": rollout.share_pairs_together,
            }
            self._evaluate(run, row, prediction, extra)
            if self.test:
                test_keys = self._key_positions(dl, run, "test")
                test_rollout = rl.rollout(self.test, test_keys, f"RL rollouts {row}, test")
                test_extra = {
                    "test_goal_reach_rate": self._goal_reach(test_rollout.trajectories, test_keys),
                    "test_subscene_pairs_together": test_rollout.share_pairs_together,
                }
                self._evaluate(run, row, test_rollout.prediction(), test_extra, split="test")
            dl_prediction = dl.predict(self.val)
            self._record(run, keys, rollout, dl_prediction)
            scenes = pick_scenes(self.val, min(3, len(self.val)))
            figure = draw_dl_vs_hybrid(
                self.val, scenes, dl_prediction, prediction, self._artifact_dir(run) / "fig4_dl_vs_hybrid.png"
            )
            run.log_artifact(figure, "figures")

    # ---- stage outputs, cached by config hash -----------------------------------------------
    def _dl_predictor(self, run: Run):
        """The job's DL stage, trained (or found) once and shared by every row that reads it."""
        from hybrid.dl.predictor import DLPredictor

        cfg = self.cfg
        out_dir = dl_output_dir(cfg)
        checkpoint = out_dir / "best.ckpt"
        if self._dl is not None:
            run.log_artifact(checkpoint, "dl")
            return self._dl
        with file_lock(out_dir.with_name(f"{out_dir.name}.lock")):  # trained once, however many commands need it
            self._ensure_dl_checkpoint(checkpoint, run)
        run.log_artifact(checkpoint, "dl")
        self._dl = DLPredictor.from_checkpoint(checkpoint)
        return self._dl

    def _ensure_dl_checkpoint(self, checkpoint: Path, run: Run) -> None:
        from hybrid.dl.train import fit

        cfg = self.cfg
        if checkpoint.exists():
            log.info("DL stage: reusing %s", checkpoint)
        else:
            from hybrid.tracking.lightning import mlflow_logger

            started = time.perf_counter()
            best = fit(
                self.data.splits["train"],
                self.val,
                cfg.model,
                cfg.trainer,
                seed=cfg.seed,
                out_dir=checkpoint.parent,
                logger=mlflow_logger(self.tracker, run),
                num_workers=cfg.data.num_workers,
                label=f"DL {run_name(cfg.model.heterogeneity, cfg.seed)}",
            )
            tmp = checkpoint.with_suffix(".tmp")
            shutil.copyfile(best, tmp)
            tmp.replace(checkpoint)
            run.log_metrics({"dl_train_seconds": time.perf_counter() - started})

    def _key_positions(self, predictor, run: Run, split: str = "val") -> KeyPositions:
        """Raw and calibrated key positions of a split, as the artifact the RL and hybrid stages read."""
        keys, stats = predictor.key_positions(self.data.splits[split])
        path = self.work_dir / "key_positions" / f"{run.run_id}_{split}.npz"
        path.parent.mkdir(parents=True, exist_ok=True)
        keys.save(str(path))
        run.log_artifact(path, "key_positions")
        prefix = "calibration_" if split == "val" else f"{split}_calibration_"
        run.log_metrics({f"{prefix}{k}": v for k, v in stats.items()})
        return keys

    def _rl_predictor(self, run: Run, row: str) -> RLPredictor:
        cfg = self.cfg
        model = rl_output_dir(cfg) / "policy.zip"
        with file_lock(model.parent.with_name(f"{model.parent.name}.lock")):
            self._ensure_rl_policy(model, run, row)
        run.log_artifact(model, "rl")
        return RLPredictor(model, cfg.policy, cfg.env, cfg.reward, cfg.rl, tracker_cfg=cfg.tracker)

    def _ensure_rl_policy(self, model: Path, run: Run, row: str) -> None:
        """Train the policy unless its stage output is complete (the model and the log of its training, which a
        reusing run replays, so that its reward and checkpoint curves are the ones the policy was trained with)."""
        from hybrid.rl.ppo import train_policy

        cfg = self.cfg
        training_log = model.with_name(RL_TRAINING_LOG)
        if model.exists() and training_log.exists():
            log.info("RL stage: reusing %s", model)
            for entry in json.loads(training_log.read_text()):  # the curves, not the training time: none was spent
                run.log_metrics({k: v for k, v in entry["metrics"].items() if k != "rl_train_seconds"}, entry["step"])
            run.set_tags({"rl_stage": "reused"})
            return
        log.info("RL stage: training PPO for %d agent-steps", cfg.rl.total_timesteps)
        logged: list[dict] = []

        def log_metrics(metrics: dict[str, float], step: int = 0) -> None:
            logged.append({"metrics": {k: float(v) for k, v in metrics.items() if v is not None}, "step": int(step)})
            run.log_metrics(metrics, step)

        started = time.perf_counter()
        trained = train_policy(
            self.data.splits["train"],
            None,
            cfg.policy,
            cfg.env,
            cfg.reward,
            cfg.rl,
            seed=cfg.seed,
            out_dir=model.parent,
            log_metrics=log_metrics,
            label=f"PPO {run_name(self._rl_row_name(), cfg.seed)}",
            evaluate_checkpoint=self._checkpoint_evaluator(),
            tracker_cfg=cfg.tracker,
        )
        if trained != model:
            trained.replace(model)
        trained_metrics = {"rl_train_seconds": time.perf_counter() - started}
        if cfg.rl.checkpoint_eval_every > 0:  # the subset size behind checkpoint_val_minADE (the report's n_scenes)
            trained_metrics["checkpoint_val_scenes"] = float(min(cfg.rl.checkpoint_eval_scenes, len(self.val)))
        log_metrics(trained_metrics)
        atomic_write(training_log, json.dumps(logged).encode())  # last: its presence marks the output complete
        run.set_tags({"rl_stage": "trained"})

    def _checkpoint_evaluator(self):
        """Val minADE of a policy mid-training: deterministic rollouts with ground-truth keys on the first
        `rl.checkpoint_eval_scenes` val scenes (the split's order, the same subset for every seed and row)."""
        cfg = self.cfg
        scenes = self.val[: cfg.rl.checkpoint_eval_scenes]
        keys = self._ground_truth_keys(scenes)

        def evaluate_policy(policy) -> float:
            predictor = RLPredictor(
                None, cfg.policy, cfg.env, cfg.reward, cfg.rl, policy=policy, tracker_cfg=cfg.tracker
            )
            return evaluate(predictor.predict(scenes, keys), scenes, cfg.eval)["minADE"]

        return evaluate_policy

    def _goal_reach(self, trajectories: np.ndarray, keys: KeyPositions) -> float:
        return goal_reach_rate(trajectories, keys.calibrated, keys.steps, self.cfg.eval.miss_threshold)

    def _ground_truth_keys(self, scenes: list[Scene] | None = None) -> KeyPositions:
        from hybrid.rl.subscene import ground_truth_key_positions

        return ground_truth_key_positions(self.val if scenes is None else scenes, self.cfg.rl.key_steps)

    def _artifact_dir(self, run: Run) -> Path:
        path = self.work_dir / "artifacts" / run.run_id
        path.mkdir(parents=True, exist_ok=True)
        return path

    def _record(self, run: Run, keys: KeyPositions, rollout, dl_prediction: Prediction | None) -> None:
        """The rerun recording of the most interactive val scenes, as a run artifact."""
        if self.cfg.tracking.rerun_scenes == 0:
            return
        best = np.argmax(keys.probabilities, axis=1)
        rows = np.arange(len(best))
        terms = {name: values[rows, best] for name, values in rollout.reward_terms.items()}
        terms["total"] = total_reward(terms, self.cfg.reward)
        recorded = RecordedRollout(rollout.positions[rows, best], terms, rollout.group[rows, best])
        scenes = pick_scenes(self.val, self.cfg.tracking.rerun_scenes)
        path = record(self._artifact_dir(run) / "rollouts.rrd", self.val, scenes, dl_prediction, keys, recorded)
        run.log_artifact(path, "rerun")

    # ---- helpers ------------------------------------------------------------------------------
    def _dl_row_name(self) -> str:
        return self.cfg.row_name or ("dl" if self.cfg.stage.name == "hybrid" else self.cfg.model.heterogeneity)

    def _hybrid_row_name(self) -> str:
        """`hybrid` with the paper's direct action, `hybrid_residual` with our residual one (README "Deviations")."""
        return "hybrid_residual" if self.cfg.policy.action == "residual" else "hybrid"

    def _rl_row_name(self) -> str:
        cfg = self.cfg
        if cfg.row_name:
            return cfg.row_name
        if cfg.tracking.ablation == "reward_weights":
            weights = "-".join(f"{weight:g}" for weight in cfg.reward.weights.values())
            return f"w{weights}_a{cfg.reward.alpha:g}"
        policy = POLICIES[cfg.policy.name].table_name
        return f"{policy}_kin" if cfg.env.kinematics else policy

    @contextmanager
    def _row_run(self, row: str) -> Iterator[Run]:
        """A child run for `row`, holding the dataset card beside the resolved config."""
        cfg = self.cfg
        tags = {
            "stage": cfg.stage.name,
            "profile": cfg.profile_name,
            "data": cfg.data.name,
            "data_manifest": self.data.manifest_hash,
            "config_hash": self.config_hash,
            "code_hash": self.code_hash,
        }
        if self.reference_hash is not None:
            tags["reference_hash"] = self.reference_hash
        if cfg.tracking.ablation is not None:
            tags["ablation"] = cfg.tracking.ablation
        params = dataclasses.asdict(cfg)
        params.pop("row_name")  # the row is the `row` tag; the override names a DL/RL row, not every row
        dataset = dataset_input(
            name=cfg.data.name,
            digest=self.data.manifest_hash,
            source=str(Path(cfg.data.root).resolve() if cfg.data.root else self.data.cache_dir.resolve()),
            profile={f"{split}_scenes": len(scenes) for split, scenes in self.data.splits.items()},
            context="val",
        )
        with self.tracker.row_run(row, cfg.seed, tags, params, self.config_yaml, dataset) as run:
            for path in card_files(self.data):
                run.log_artifact(path, "dataset_card")
            yield run

    def _evaluate(
        self,
        run: Run,
        row: str,
        prediction: Prediction,
        extra: dict[str, float] | None = None,
        split: str = "val",
    ) -> None:
        """Log the row's metrics on `split` as `<split>_*`. The DL checkpoint is chosen on val; the test
        split is scored once, by the same predictor, so its numbers are not selected on."""
        if not np.isfinite(prediction.trajectories).all():
            raise NonFiniteResult(f"row {row}: the predictor produced non-finite positions on {split}; nothing logged")
        evaluated = self._evaluate_split(run, split, prediction, f"evaluation {row}")
        metrics = {f"{split}_{k}": v for k, v in evaluated.items()}
        metrics[f"{split}_mode_entropy"] = mode_entropy(prediction.probabilities)
        metrics.update(extra or {})
        metrics["data_skipped_files"] = float(len(self.data.skipped))
        bad = [k for k, v in metrics.items() if not np.isfinite(v)]
        if bad:
            raise NonFiniteResult(f"row {row}: non-finite metrics {bad}; nothing was logged")
        run.log_metrics(metrics)
        self.results.setdefault(row, {}).update(metrics)

    def _evaluate_split(
        self,
        run: Run,
        name: str,
        prediction: Prediction,
        label: str = "evaluation",
        scenes: list[Scene] | None = None,
    ) -> dict[str, float]:
        """The means of `evaluate` on `scenes`, by default the whole split (`val` or `test`, by the prefix of
        `name`); its per-scene table is logged as `per_scene/<name>.parquet`, so that the report can pair two
        rows scene by scene (on the scenes both score)."""
        scenes = self.data.splits[name.split("_")[0]] if scenes is None else scenes
        means, table = evaluate_scenes(prediction, scenes, self.cfg.eval, label)
        path = self._artifact_dir(run) / f"{name}.parquet"
        atomic_write(path, table.to_parquet(index=False))
        run.log_artifact(path, PER_SCENE_DIR)
        return means


def mode_entropy(probabilities: np.ndarray) -> float:
    """Mean entropy (nats) of the mode probabilities over the predicted agents: log K for uniform modes,
    0 for a single sure mode, so it says how informative the probabilities are."""
    p = np.clip(probabilities.astype(np.float64), 1e-12, 1.0)
    return float(-(p * np.log(p)).sum(axis=-1).mean()) if p.size else 0.0


def run_stage(cfg: Config, config_yaml: str, tracker: Tracker) -> Results:
    return StageRunner(cfg, config_yaml, tracker).run()
