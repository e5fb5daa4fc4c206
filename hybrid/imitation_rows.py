"""Table 3's `<policy>_kin_dagger` rows: the paper's direct-action policy trained by imitation of the kinematic
tracker (DAgger, hybrid/rl/imitation.py) instead of by PPO, scored with Table 3's rollout and metrics (README
"Deviations").

The rows are registered with `hybrid.stages.ROWS` from here (`register_rows`, which the entry points call), not
in `hybrid.stages`: every row's key holds the source of `hybrid.stages` (`row_code_hash`), so a row added there
would key every row of the study anew, while one added here keys only its own runs (this module's closure).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

from hybrid.core.files import atomic_write, file_lock
from hybrid.core.hashing import code_hash, config_hash
from hybrid.core.validation import ConfigError
from hybrid.rl.config import RLConfig
from hybrid.rl.imitation import ImitationConfig, behaviour_clone, training_setup
from hybrid.rl.policy import POLICIES
from hybrid.rl.ppo import MODEL_FILE, save_atomically
from hybrid.rl.rollout import RLPredictor
from hybrid.stages import KEY_LENGTH, RL_ROW_MODULES, RL_TRAINING_LOG, ROWS, StageRunner, register_row
from hybrid.tracking.runs import Run, run_name

IMITATION_MODULES = ("hybrid.rl.imitation", "hybrid.rl.ppo", __name__)  # what a cloned policy is built by
DAGGER_CONFIG = ImitationConfig()  # the measured fits (README "Measured for the next study"); in the key


def dagger_output_dir(runner: StageRunner) -> Path:
    """Where the row's cloned policy lives: keyed by what cloning reads (the data, policy, env, reward, the RL
    stage's pool, slots and budget, the tracker it imitates, the seed, the DAgger settings and the code)."""
    cfg = runner.cfg
    sections = (cfg.data, cfg.policy, cfg.env, cfg.reward, cfg.rl, cfg.tracker, cfg.seed, DAGGER_CONFIG)
    key = config_hash(*sections, code_hash(*IMITATION_MODULES))
    return runner.work_dir / "rl_dagger" / key[:KEY_LENGTH]


def dagger_config(rl_cfg: RLConfig, horizon: int) -> ImitationConfig:
    """`DAGGER_CONFIG` on PPO's budget: the tracker drives as many whole episodes of every slot as fit in
    `rl.total_timesteps` agent-steps (at least one), and each DAgger round adds half as many, so a profile or
    an override that shrinks PPO's training shrinks the clone's alike."""
    episodes = max(1, rl_cfg.total_timesteps // (rl_cfg.num_envs * horizon))
    return dataclasses.replace(DAGGER_CONFIG, episodes=episodes, dagger_episodes=max(1, episodes // 2))


def dagger_row(policy: str) -> Callable[[StageRunner], None]:
    """The row of `policy` (a `policy.name`) on the bicycle model, the only env whose action the tracker gives."""
    kind = dagger_row_name(policy)

    def run_row(runner: StageRunner) -> None:
        """Clone (or find) the row's policy, then score it on every val scene with ground-truth keys, as the
        PPO rows are (without their untrained check: the initial weights are those of the PPO row's check)."""
        cfg = runner.cfg
        if cfg.policy.name != policy or not cfg.env.kinematics or cfg.policy.action != "direct":
            raise ConfigError(
                f"config key 'stage.rows' names {kind}, which clones the tracker into policy={policy} with "
                f"env=kinematic and policy.action=direct; this job has policy={cfg.policy.name}, "
                f"env.kinematics={cfg.env.kinematics}, policy.action={cfg.policy.action} (conf/row/{kind}.yaml)"
            )
        with runner._row_run(kind) as run:
            keys = runner._ground_truth_keys()
            model = dagger_output_dir(runner) / MODEL_FILE
            with file_lock(model.parent.with_name(f"{model.parent.name}.lock")):
                ensure_dagger_policy(runner, model, run)
            run.log_artifact(model, "rl")
            predictor = RLPredictor(model, cfg.policy, cfg.env, cfg.reward, cfg.rl, tracker_cfg=cfg.tracker)
            rollout = predictor.rollout(runner.val, keys, f"RL rollouts {run_name(kind, cfg.seed)}, cloned")
            extra = {
                "val_goal_reach_rate": runner._goal_reach(rollout.trajectories, keys),
                "val_subscene_pairs_together": rollout.share_pairs_together,
            }
            runner._evaluate(run, kind, rollout.prediction(), extra)
            runner._record(run, keys, rollout, dl_prediction=None)

    return run_row


def dagger_row_name(policy: str) -> str:
    return f"{POLICIES[policy].table_name}_kin_dagger"


def register_rows() -> None:
    """Add a row per policy to `hybrid.stages.ROWS`, named as Table 3 names its PPO row plus `_dagger`, once per
    process. Entry points call it before checking `stage.rows`: the worker processes of a sweep run the entry's
    function, not its module's imports."""
    for policy in POLICIES.names():
        kind = dagger_row_name(policy)
        if kind not in ROWS.names():
            register_row(kind, *RL_ROW_MODULES, *IMITATION_MODULES)(dagger_row(policy))


def ensure_dagger_policy(runner: StageRunner, model: Path, run: Run) -> None:
    """Clone the tracker into the row's initial policy unless the output is complete (the model and the log of
    its rounds, which a reusing run replays as `dagger_*` metrics, step = round)."""
    cfg = runner.cfg
    training_log = model.with_name(RL_TRAINING_LOG)
    if model.exists() and training_log.exists():
        for entry in json.loads(training_log.read_text()):  # the rounds, not the training time: none was spent
            run.log_metrics({k: v for k, v in entry["metrics"].items() if k != "rl_train_seconds"}, entry["step"])
        run.set_tags({"rl_stage": "reused"})
        return
    started = time.perf_counter()
    env, tracker, ppo = training_setup(
        runner.data.splits["train"], cfg.policy, cfg.env, cfg.reward, cfg.rl, cfg.tracker, cfg.seed
    )
    logged: list[dict] = []

    def log_round(entry: dict[str, float]) -> None:
        metrics = {f"dagger_{name}": value for name, value in entry.items() if name != "round"}
        logged.append({"metrics": metrics, "step": int(entry["round"])})
        run.log_metrics(metrics, int(entry["round"]))

    behaviour_clone(env, tracker, ppo.policy, dagger_config(cfg.rl, env.horizon), cfg.seed, log_round=log_round)
    save_atomically(ppo, model)
    seconds = {"rl_train_seconds": time.perf_counter() - started}
    run.log_metrics(seconds)
    logged.append({"metrics": seconds, "step": 0})
    atomic_write(training_log, json.dumps(logged).encode())  # last: its presence marks the output complete
    run.set_tags({"rl_stage": "trained"})
