"""The `dl_ensemble` row: the job's DL stage and `ENSEMBLE_SIZE - 1` more of the same config at other seeds,
fused into K modes (`hybrid.dl.ensemble.DLEnsemble`; README "Deviations": an ensemble is not the paper's method).

Registered with `hybrid.stages.ROWS` from here, as the DAgger rows are (hybrid/imitation_rows.py), so that its
settings and code key only its own runs. Member 0 is the job's own DL stage, the one the `dl` row scores, so
the two rows pair seed by seed; member i trains with `seed + MEMBER_SEED_STRIDE * i`, so the members of the
study's seeds 0, 1, 2 never coincide.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from pathlib import Path

from lightning.pytorch.loggers import MLFlowLogger

from hybrid.config import Config
from hybrid.core.files import file_lock
from hybrid.dl.ensemble import FUSION_RADIUS, DLEnsemble
from hybrid.dl.predictor import DLPredictor
from hybrid.dl.train import fit
from hybrid.stages import DL_ROW_MODULES, ROWS, StageRunner, dl_output_dir, register_row
from hybrid.tracking.runs import Run, run_name

ROW = "dl_ensemble"
ENSEMBLE_SIZE = 2  # members; README "real_dev" measures two
MEMBER_SEED_STRIDE = 100
ENSEMBLE_MODULES = ("hybrid.dl.ensemble", __name__)


def member_seeds(seed: int) -> list[int]:
    return [seed + MEMBER_SEED_STRIDE * i for i in range(ENSEMBLE_SIZE)]


def member_checkpoint(cfg: Config, seed: int) -> Path:
    """Where a member trains: where a `dl` row at `seed` keeps its stage, so either row reuses the other's."""
    return dl_output_dir(dataclasses.replace(cfg, seed=seed)) / "best.ckpt"


def member_artifact_dir(seed: int) -> str:
    """The folder of a row run's artifacts that holds the member's checkpoint (`hybrid.predict` reads it)."""
    return f"dl_seed{seed}"


def member_predictor(runner: StageRunner, seed: int, run: Run) -> DLPredictor:
    """The DL stage of the job's config at `seed`, trained (or found) where a `dl` row at that seed keeps it
    (`dl_output_dir`), so either row reuses what the other trained. Member 0 is the runner's own stage; the
    others train as `StageRunner._ensure_dl_checkpoint` does, their per-epoch curves prefixed by their seed."""
    if seed == runner.cfg.seed:
        return runner._dl_predictor(run)
    cfg = dataclasses.replace(runner.cfg, seed=seed)
    checkpoint = member_checkpoint(runner.cfg, seed)
    out_dir = checkpoint.parent
    with file_lock(out_dir.with_name(f"{out_dir.name}.lock")):  # trained once, however many commands need it
        if not checkpoint.exists():
            started = time.perf_counter()
            logger = MLFlowLogger(
                tracking_uri=runner.tracker.uri, run_id=run.run_id, log_model=False, prefix=f"seed{seed}"
            )
            best = fit(
                runner.data.splits["train"],
                runner.val,
                cfg.model,
                cfg.trainer,
                seed=seed,
                out_dir=out_dir,
                logger=logger,
                num_workers=cfg.data.num_workers,
                label=f"DL {run_name(cfg.model.heterogeneity, seed)}",
            )
            tmp = checkpoint.with_suffix(".tmp")
            shutil.copyfile(best, tmp)
            tmp.replace(checkpoint)
            run.log_metrics({f"seed{seed}_dl_train_seconds": time.perf_counter() - started})
    run.log_artifact(checkpoint, member_artifact_dir(seed))
    return DLPredictor.from_checkpoint(checkpoint)


def run_row(runner: StageRunner) -> None:
    """Train (or find) every member, then score each member and the fused ensemble on val (and test)."""
    seeds = member_seeds(runner.cfg.seed)
    with runner._row_run(ROW) as run:
        members = [member_predictor(runner, seed, run) for seed in seeds]
        ensemble = DLEnsemble(members, FUSION_RADIUS)
        run.log_params({"ensemble_seeds": ",".join(map(str, seeds)), "ensemble_fusion_radius": FUSION_RADIUS})
        for split, scenes in runner._scored_splits():
            predictions = [member.predict(scenes) for member in members]
            extra = {}
            for seed, prediction in zip(seeds, predictions, strict=True):
                means = runner._evaluate_split(run, f"{split}_seed{seed}", prediction, f"evaluation {ROW} seed {seed}")
                extra |= {f"{split}_seed{seed}_{name}": value for name, value in means.items()}
            runner._evaluate(run, ROW, ensemble.predict(scenes, predictions), extra, split=split)


def register_rows() -> None:
    """Add the row to `hybrid.stages.ROWS` once per process (entry points call it before checking
    `stage.rows`, as they call `hybrid.imitation_rows.register_rows`)."""
    if ROW not in ROWS.names():
        register_row(ROW, *DL_ROW_MODULES, *ENSEMBLE_MODULES)(run_row)
