"""The stages composed in one place: data → DL → key positions → RL → predictions → metrics → runs.

Each stage output (DL checkpoint, key positions, RL model) lives under `work_dir/<stage>/<hash>/`,
where the hash covers exactly the config the output depends on; a matching output is reused.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import time
from pathlib import Path

import numpy as np

from hybrid.config import Config
from hybrid.data.scene import Scene
from hybrid.data.sources import LoadedData, load_splits
from hybrid.eval.baselines import ConstantVelocityPredictor, LaneFollowingPredictor, SplinePredictor
from hybrid.eval.evaluate import evaluate
from hybrid.eval.prediction import KeyPositions, Prediction
from hybrid.tracking.runs import Run, Tracker, git_state

log = logging.getLogger(__name__)

Results = dict[str, dict[str, float]]


def config_hash(*sections: object) -> str:
    """A stable short hash of config sections (dataclasses or plain values)."""
    payload = [dataclasses.asdict(s) if dataclasses.is_dataclass(s) else s for s in sections]
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


class StageRunner:
    """Runs the rows of one job's stage, logging each row as its own child run."""

    def __init__(self, cfg: Config, config_yaml: str, tracker: Tracker) -> None:
        self.cfg = cfg
        self.config_yaml = config_yaml
        self.tracker = tracker
        self.work_dir = Path(cfg.work_dir)
        self.data: LoadedData = load_splits(cfg.data)
        self.val: list[Scene] = self.data.splits["val"]
        if not self.val:
            raise ValueError(f"the val split of data={cfg.data.name} is empty: nothing to evaluate")
        self.results: Results = {}
        config = dataclasses.asdict(cfg)
        config.pop("tracking")
        self.config_hash = config_hash(config, git_state()["git_commit"])

    # ---- rows -------------------------------------------------------------------------------
    def run(self) -> Results:
        """Each row of the stage, skipping rows whose finished run (same config hash) is already in MLflow."""
        for kind in self.cfg.stage.rows:
            name = self._row_name(kind)
            finished = self.tracker.finished_row(name, self.config_hash) if self.cfg.tracking.skip_finished else None
            if finished is not None:
                log.info("row %s: a finished run with config hash %s exists; skipping", name, self.config_hash)
                self.results[name] = finished
                continue
            getattr(self, f"_row_{kind}")()
        return self.results

    def _row_name(self, kind: str) -> str:
        if kind == "dl":
            return self._dl_row_name()
        if kind == "rl":
            return self._rl_row_name()
        return kind

    def _row_cv(self) -> None:
        with self._row_run("cv") as run:
            self._evaluate(run, "cv", ConstantVelocityPredictor(num_modes=self.cfg.model.num_modes).predict(self.val))

    def _row_lane_follow(self) -> None:
        with self._row_run("lane_follow") as run:
            predictor = LaneFollowingPredictor(num_modes=self.cfg.model.num_modes)
            self._evaluate(run, "lane_follow", predictor.predict(self.val))

    def _row_dl(self) -> None:
        row = self._dl_row_name()
        with self._row_run(row) as run:
            predictor = self._dl_predictor(run)
            self._evaluate(run, row, predictor.predict(self.val))
            self._key_positions(predictor, run)

    def _row_dl_spline(self) -> None:
        with self._row_run("dl_spline") as run:
            keys = self._key_positions(self._dl_predictor(run), run)
            self._evaluate(run, "dl_spline", SplinePredictor(keys).predict(self.val))

    def _row_rl(self) -> None:
        from hybrid.rl.subscene import ground_truth_key_positions

        row = self._rl_row_name()
        with self._row_run(row) as run:
            keys = ground_truth_key_positions(self.val, self.cfg.rl.key_steps)
            predictor = self._rl_predictor(run)
            self._evaluate(run, row, predictor.predict(self.val, keys), extra=self._goal_reach(predictor, keys))

    def _row_spline(self) -> None:
        from hybrid.rl.subscene import ground_truth_key_positions

        with self._row_run("spline") as run:
            keys = ground_truth_key_positions(self.val, self.cfg.rl.key_steps)
            self._evaluate(run, "spline", SplinePredictor(keys).predict(self.val))

    def _row_hybrid(self) -> None:
        with self._row_run("hybrid") as run:
            keys = self._key_positions(self._dl_predictor(run), run)
            predictor = self._rl_predictor(run)
            self._evaluate(run, "hybrid", predictor.predict(self.val, keys))

    # ---- stage outputs, cached by config hash -----------------------------------------------
    def _dl_predictor(self, run: Run):
        from hybrid.dl.predictor import DLPredictor
        from hybrid.dl.train import fit

        cfg = self.cfg
        out_dir = self.work_dir / "dl" / config_hash(cfg.data, cfg.model, cfg.trainer, cfg.seed)
        checkpoint = out_dir / "best.ckpt"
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
                out_dir=out_dir,
                logger=mlflow_logger(self.tracker, run),
                num_workers=cfg.data.num_workers,
            )
            if best != checkpoint:
                best.replace(checkpoint)
            run.log_metrics({"dl_train_seconds": time.perf_counter() - started})
        run.log_artifact(checkpoint, "dl")
        return DLPredictor.from_checkpoint(checkpoint)

    def _key_positions(self, predictor, run: Run) -> KeyPositions:
        keys, stats = predictor.key_positions(self.val)
        path = self.work_dir / "key_positions" / f"{run.run_id}_val.npz"
        path.parent.mkdir(parents=True, exist_ok=True)
        keys.save(str(path))
        run.log_artifact(path, "key_positions")
        run.log_metrics({f"calibration_{k}": v for k, v in stats.items()})
        return keys

    def _rl_predictor(self, run: Run):
        from hybrid.rl.ppo import train_policy
        from hybrid.rl.rollout import RLPredictor

        cfg = self.cfg
        sections = (cfg.data, cfg.policy, cfg.env, cfg.reward, cfg.rl, cfg.seed)
        out_dir = self.work_dir / "rl" / config_hash(*sections)
        model = out_dir / "model.zip"
        if model.exists():
            log.info("RL stage: reusing %s", model)
        else:
            started = time.perf_counter()
            trained = train_policy(
                self.data.splits["train"],
                None,
                cfg.policy,
                cfg.env,
                cfg.reward,
                cfg.rl,
                seed=cfg.seed,
                out_dir=out_dir,
                log_metrics=run.log_metrics,
            )
            if trained != model:
                trained.replace(model)
            run.log_metrics({"rl_train_seconds": time.perf_counter() - started})
        run.log_artifact(model, "rl")
        return RLPredictor(model, cfg.policy, cfg.env, cfg.reward, cfg.rl)

    def _goal_reach(self, predictor, keys: KeyPositions) -> dict[str, float]:
        return {}

    # ---- helpers ------------------------------------------------------------------------------
    def _dl_row_name(self) -> str:
        return self.cfg.row_name or ("dl" if self.cfg.stage.name == "hybrid" else self.cfg.model.heterogeneity)

    def _rl_row_name(self) -> str:
        cfg = self.cfg
        if cfg.row_name:
            return cfg.row_name
        if cfg.tracking.ablation == "reward_weights":
            r = cfg.reward
            return f"w{r.w_goal:g}-{r.w_smooth:g}-{r.w_collision:g}_a{r.alpha:g}"
        policy = "transformer" if cfg.policy.name == "transformer" else "vanilla"
        return f"{policy}_kin" if cfg.env.kinematics else policy

    def _row_run(self, row: str):
        cfg = self.cfg
        tags = {
            "ablation": str(cfg.tracking.ablation),
            "stage": cfg.stage.name,
            "profile": cfg.profile_name,
            "seed": str(cfg.seed),
            "data": cfg.data.name,
            "data_manifest": self.data.manifest_hash,
            "config_hash": self.config_hash,
        }
        return self.tracker.row_run(row, tags, dataclasses.asdict(cfg), self.config_yaml)

    def _evaluate(self, run: Run, row: str, prediction: Prediction, extra: dict[str, float] | None = None) -> None:
        metrics = {f"val_{k}": v for k, v in evaluate(prediction, self.val, self.cfg.eval).items()}
        metrics.update(extra or {})
        metrics["data_skipped_files"] = float(len(self.data.skipped))
        bad = [k for k, v in metrics.items() if not np.isfinite(v)]
        if bad:
            raise FloatingPointError(f"row {row}: non-finite metrics {bad}")
        run.log_metrics(metrics)
        self.results[row] = metrics


def run_stage(cfg: Config, config_yaml: str, tracker: Tracker) -> Results:
    return StageRunner(cfg, config_yaml, tracker).run()
