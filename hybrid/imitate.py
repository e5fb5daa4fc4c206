"""`python -m hybrid.imitate`: clone the tracker into a row's policy (DAgger) and score it as Table 3 does.

A diagnostic of the RL stage (hybrid/rl/imitation.py): can the policy of a row represent the kinematic
tracker, from what it observes, and does PPO keep what it was given? It learns on PPO's own training env
(`rl.train_fraction` of the train split, ground-truth keys, `rl.num_envs` slots, the job's env and reward
config), is scored after every round on the first `--val-scenes` val scenes with ground-truth keys (the
rollout and metrics of Table 3's rows), and with `--finetune-steps` is then trained by PPO from the cloned
weights (with `--critic-episodes`, after its value head is fitted to the cloned policy's returns) and scored
again. The trailing arguments are the job's Hydra overrides, as for `python -m hybrid.train`:

    python -m hybrid.imitate --rounds 3 --finetune-steps 80000 row=transformer_kin seed=0

Prints a JSON line per entry (the tracker itself, the initial weights, each round, the fine-tuned policy) and writes
`imitation.json` (the options, the job's overrides and every entry) and `policy.zip` (the SB3 PPO model
after the last phase) under `--out`. Nothing here is part of a study's rows."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from hybrid.config import Config, register_configs, to_config
from hybrid.core.errors import exit_on_user_error
from hybrid.core.files import atomic_write
from hybrid.core.validation import ConfigError, check_range
from hybrid.data.sources import load_splits
from hybrid.eval.evaluate import evaluate
from hybrid.eval.metrics import goal_reach_rate
from hybrid.rl.imitation import ImitationConfig, behaviour_clone, training_setup, warm_up_critic
from hybrid.rl.ppo import save_atomically
from hybrid.rl.reward import total_reward
from hybrid.rl.rollout import RLPredictor, TrackerPredictor
from hybrid.rl.subscene import ground_truth_key_positions
from hybrid.runtime import configure_threads

CONF_DIR = Path(__file__).parents[1] / "conf"
SCORED = ("minADE", "minFDE", "DAC", "feasible_rate")
Entry = dict[str, float | str]  # a record line: its phase (tracker, initial, clone, critic, ppo), what it measured


def compose_job(overrides: list[str]) -> Config:
    register_configs()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        return to_config(compose("config", overrides=overrides))


def run(imitation: ImitationConfig, cfg: Config, finetune_steps: int, val_scenes: int, out: Path) -> list[Entry]:
    """Clone, score every round, fine-tune with PPO for `finetune_steps` agent-steps (0: none) and score again;
    writes `out/policy.zip` and returns the entries."""
    if cfg.policy.action != "direct":
        raise ConfigError(
            f"config key 'policy.action' = {cfg.policy.action!r}: imitation clones the tracker into a direct-action "
            "policy (a residual policy's zero correction already is the tracker)"
        )
    data = load_splits(cfg.data)
    train, val = data.splits["train"], data.splits["val"][:val_scenes]
    env, tracker, model = training_setup(train, cfg.policy, cfg.env, cfg.reward, cfg.rl, cfg.tracker, cfg.seed)
    val_keys = ground_truth_key_positions(val, cfg.rl.key_steps)

    def score(_: int = 0, predictor: RLPredictor | TrackerPredictor | None = None) -> dict[str, float]:
        """The val metrics of the policy as it is now (or of `predictor`), and the mean episode return of each
        reward term and of their weighted sum (own, before the sub-scene mix): did PPO trade one for the other?"""
        if predictor is None:
            predictor = RLPredictor(None, cfg.policy, cfg.env, cfg.reward, cfg.rl, policy=model.policy)
        rollout = predictor.rollout(val, val_keys)
        prediction = rollout.prediction()
        metrics = evaluate(prediction, val, cfg.eval)
        scored = {f"val_{name}": float(metrics[name]) for name in SCORED if name in metrics}
        scored["val_goal_reach_rate"] = goal_reach_rate(
            prediction.trajectories, val_keys.calibrated, val_keys.steps, cfg.eval.miss_threshold
        )
        returns = {name: terms.sum(axis=-1) for name, terms in rollout.reward_terms.items()}  # [N, K] per term
        returns["return"] = total_reward(returns, cfg.reward)
        return scored | {f"val_{name}": float(values.mean()) for name, values in returns.items()}

    entries: list[Entry] = []

    def log(entry: Entry) -> None:
        entries.append(entry)
        print(json.dumps(entry), flush=True)

    def log_round(entry: dict[str, float]) -> None:
        log({"phase": "clone"} | entry)

    log({"phase": "tracker"} | score(predictor=TrackerPredictor(cfg.tracker, cfg.env, cfg.reward, cfg.rl)))
    log({"phase": "initial"} | score())
    behaviour_clone(env, tracker, model.policy, imitation, cfg.seed, after_round=score, log_round=log_round)
    if finetune_steps > 0:  # PPO from the cloned weights, as a warm start would run it
        started = time.perf_counter()
        if imitation.critic_episodes > 0:
            loss = warm_up_critic(env, model.policy, imitation, cfg.rl.gamma, torch.Generator().manual_seed(cfg.seed))
            log({"phase": "critic", "loss": loss, "critic_seconds": time.perf_counter() - started})
            started = time.perf_counter()
        model.learn(finetune_steps)
        seconds = time.perf_counter() - started
        log({"phase": "ppo", "timesteps": float(model.num_timesteps), "ppo_seconds": seconds} | score())
    out.mkdir(parents=True, exist_ok=True)
    save_atomically(model, out / "policy.zip")
    return entries


@exit_on_user_error("hybrid.imitate")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for field in dataclasses.fields(ImitationConfig):
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=type(field.default), default=field.default)
    parser.add_argument("--finetune-steps", type=int, default=0, help="PPO agent-steps from the cloned weights")
    parser.add_argument("--val-scenes", type=int, default=250, help="the first val scenes every round is scored on")
    parser.add_argument("--out", type=Path, default=None, help="default: .cache/imitation/<row>_seed<seed>")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of the job, e.g. row=transformer_kin seed=0")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    imitation = ImitationConfig(**{f.name: getattr(args, f.name) for f in dataclasses.fields(ImitationConfig)})
    check_range("--finetune-steps", args.finetune_steps, 0, 10**9)
    check_range("--val-scenes", args.val_scenes, 1, 10**7)
    cfg = compose_job(args.overrides)
    configure_threads(cfg.num_threads)
    out = args.out or Path(".cache/imitation") / f"{cfg.row_name or cfg.policy.name}_seed{cfg.seed}"
    entries = run(imitation, cfg, args.finetune_steps, args.val_scenes, out)
    record = {
        "imitation": dataclasses.asdict(imitation),
        "finetune_steps": args.finetune_steps,
        "val_scenes": args.val_scenes,
        "overrides": args.overrides,
        "entries": entries,
    }
    atomic_write(out / "imitation.json", json.dumps(record, indent=1).encode())


if __name__ == "__main__":
    main()
