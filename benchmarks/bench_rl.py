"""RL-stage speed: the batched sub-scene VecEnv vs a per-agent gymnasium env, and PPO end to end.

PPO runs with the default profile's settings (`conf/profile/default.yaml` and the policy group, composed
by Hydra) beside today's eager fp32 reference of the same configuration: SB3's own update loop
(`rl.update=sb3`) over nn.TransformerEncoder/Decoder (`policy.lean_forward=false`) in fp32. Their ratio
is `ppo_speedup_vs_eager_fp32`; the runs alternate (reference, default, reference, ...) so that load on
a shared machine hits both alike, and each figure is the median over the repeats. Each lever is also
measured alone against the same reference (`ppo_levers`), and the reference runs once more with the
fused flash attention kernel that the math kernel replaces on CPU (`policy.cpu_attention_kernel=auto`).
Outside `--quick`, `ppo_compiled_update` sets the default PPO beside itself with the update's forward under
`torch.compile`, both warm (`compiled_update`). `ppo_roofline` counts the FLOPs of one eager fp32 `learn` on a
run of its own: at the fp32 matmul ceiling they would take `bound_over_eager` times less than eager fp32's wall
time, the most that any lever keeping those FLOPs can buy.
Both envs run the same vehicle model, observation and reward code on synthetic scenes; the per-agent env
drives one agent per env (the other agents of its group replay a constant-velocity motion, so there is
no sub-scene reward mixing) and is wrapped in SB3's DummyVecEnv, as a plain implementation would be.
`rollout_speedup_vs_every_segment` times an evaluation rollout (the kinematic tracker on ground-truth keys,
every agent of every scene at once, as the stages score a split) with the collision term over the road-boundary
segments each slot can reach (`SubSceneVecEnv._select_boundary`) against the same rollout over every segment of
the group, alternating; both must give identical trajectories and reward terms.
Prints JSON: `python -m benchmarks.bench_rl [--quick]`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from benchmarks.bench_dl import count_flops, matmul_gflops
from hybrid.config import Config
from hybrid.data.config import SyntheticConfig
from hybrid.data.synthetic.generate import generate_scenes
from hybrid.rl import reward as rewards
from hybrid.rl import vehicle
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig, TrackerConfig
from hybrid.rl.env import SubSceneVecEnv, action_space, agent_features, lane_features, motion_features
from hybrid.rl.env import observation_space as make_observation_space
from hybrid.rl.pool import EpisodePool, build_pool
from hybrid.rl.ppo import make_model
from hybrid.rl.rollout import TrackerPredictor
from hybrid.rl.subscene import ground_truth_key_positions
from hybrid.runtime import configure_threads

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
DT = 0.1


class PerAgentEnv(gym.Env):
    """One agent of one group per env; its group mates move at constant velocity."""

    def __init__(
        self, pool: EpisodePool, env_cfg: EnvConfig, reward_cfg: RewardConfig, key_steps: list[int], seed: int
    ):
        self.pool, self.env_cfg, self.reward_cfg = pool, env_cfg, reward_cfg
        self.key_steps = np.asarray(key_steps)
        self.horizon = int(self.key_steps.max())
        self.observation_space = make_observation_space(env_cfg)
        self.action_space = action_space()
        self._rng = np.random.default_rng(seed)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        pool = self.pool
        self.record = int(self._rng.integers(len(pool)))
        self.member = int(self._rng.integers(pool.num_agents[self.record]))
        r, m = self.record, [self.member]
        self.state = vehicle.initial_state(
            pool.start_position[r, m],
            pool.start_heading[r, m],
            pool.start_velocity[r, m],
            pool.start_yaw_rate[r, m],
            self.env_cfg,
        )
        # the group mates it observes: the `max_agents` nearest at the start (a group may hold more)
        mates = np.delete(np.arange(pool.num_agents[r]), self.member)
        gap = np.linalg.norm(pool.start_position[r, mates] - pool.start_position[r, self.member], axis=-1)
        count = self.env_cfg.max_agents
        self.mates = np.zeros(count, np.int64)
        chosen = np.sort(mates[np.argsort(gap, kind="stable")[:count]])
        self.mates[: len(chosen)] = chosen
        self.others_valid = (np.arange(count) < len(chosen))[None]
        keys = pool.key_positions[r, m]  # [1, n_key, 2]
        if self.reward_cfg.goal_form == "interpolated":
            self.centre = rewards.goal_path(pool.start_position[r, m], keys, self.key_steps)[0]
        else:
            self.centre = keys[0, np.searchsorted(self.key_steps, np.arange(1, self.horizon + 1))]
        self.t = 0
        return self._observe(), {}

    def _others(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, mates = self.record, self.mates
        velocity = self.pool.start_velocity[r, mates][None]
        position = self.pool.start_position[r, mates][None] + velocity * self.t * DT
        return position, self.pool.start_heading[r, mates][None], velocity

    def _observe(self) -> dict[str, np.ndarray]:
        pool, r, cfg = self.pool, self.record, self.env_cfg
        goal_index = np.searchsorted(self.key_steps, min(self.t + 1, self.horizon))
        goal = pool.key_positions[r, self.member, goal_index][None]
        time_left = (self.key_steps[goal_index] - self.t) * DT
        position, heading, velocity = self._others()
        lanes = cfg.max_lanes  # the group's lanes nearest its members (the batched env picks them per agent)
        target = self.centre[[min(self.t, self.horizon - 1)]]
        observation = {
            "motion": motion_features(
                self.state, goal, target, time_left, pool.reference[[r]], self.horizon * DT, DT, cfg
            ),
            "lanes": lane_features(
                self.state,
                pool.node_position[[r], :lanes],
                pool.node_direction[[r], :lanes],
                pool.node_offset[[r], :lanes],
                pool.lane_passable[[r], :lanes, self.t],
                pool.lane_valid[[r], :lanes],
                cfg,
            ),
            "lanes_mask": pool.lane_valid[[r], :lanes].astype(np.float32),
            "agents": agent_features(self.state, position, heading, velocity, self.others_valid, cfg),
            "agents_mask": self.others_valid.astype(np.float32),
        }
        return {key: value[0] for key, value in observation.items()}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        pool, r, cfg = self.pool, self.record, self.reward_cfg
        self.state = vehicle.step(self.state, np.asarray(action, np.float32)[None], self.env_cfg, DT)
        self.t += 1
        goal_index = np.searchsorted(self.key_steps, self.t)
        at_key = self.key_steps[goal_index] == self.t
        position = self.state.position
        goal = rewards.goal_reward(position, self.centre[[self.t - 1]], at_key, cfg)
        smooth = rewards.smooth_reward(self.state.accel, self.state.angle_increment, cfg)
        to_agents = rewards.min_distance_to_points(position, self._others()[0], self.others_valid)
        to_road = rewards.min_distance_to_segments(
            position, pool.boundary_start[[r]], pool.boundary_end[[r]], pool.boundary_valid[[r]]
        )
        collision = rewards.collision_reward(np.minimum(to_agents, to_road), cfg)
        terms = {"goal": goal, "smooth": smooth, "collision": collision}
        own = rewards.total_reward(terms, cfg)
        info = {name: float(values[0]) for name, values in terms.items()}
        return self._observe(), float(own[0]), self.t >= self.horizon, False, info


class TimedVecEnv(VecEnvWrapper):
    """Accumulates the wall time spent inside the wrapped env's reset and step."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self) -> Any:
        start = time.perf_counter()
        observation = self.venv.reset()
        self.seconds += time.perf_counter() - start
        return observation

    def step_wait(self) -> Any:
        start = time.perf_counter()
        result = self.venv.step_wait()
        self.seconds += time.perf_counter() - start
        return result


def _pool(num_scenes: int, env_cfg: EnvConfig, rl_cfg: RLConfig) -> EpisodePool:
    scenes = generate_scenes(SyntheticConfig(), 20, 30, DT, seed=0, count=num_scenes)
    return build_pool(scenes, ground_truth_key_positions(scenes, rl_cfg.key_steps), env_cfg, rl_cfg)


def _batched(pool: EpisodePool, env_cfg: EnvConfig, rl_cfg: RLConfig, num_envs: int) -> SubSceneVecEnv:
    return SubSceneVecEnv(pool, env_cfg, RewardConfig(), rl_cfg.key_steps, DT, num_envs, seed=0)


def _per_agent(pool: EpisodePool, env_cfg: EnvConfig, rl_cfg: RLConfig, num_envs: int) -> DummyVecEnv:
    def make(index: int):
        return lambda: PerAgentEnv(pool, env_cfg, RewardConfig(), rl_cfg.key_steps, seed=index)

    return DummyVecEnv([make(i) for i in range(num_envs)])


def env_agent_steps_per_s(env: VecEnv, steps: int, repeats: int) -> float:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, env.num_envs, 2)).astype(np.float32)
    rates = []
    for _ in range(repeats):
        env.reset()
        start = time.perf_counter()
        for action in actions:
            env.step(action)
        rates.append(steps * env.num_envs / (time.perf_counter() - start))
    return statistics.median(rates)


def ppo_split(env: VecEnv, rl_cfg: RLConfig, seed: int, policy_cfg: PolicyConfig) -> dict[str, float]:
    """PPO with the Transformer policy: agent-steps/s end to end and the env / inference / update split."""
    timed = TimedVecEnv(env)
    model = make_model(timed, policy_cfg, rl_cfg, seed)
    seconds = {"collect": 0.0, "update": 0.0}

    def timed_call(name: str, function):
        def call(*args, **kwargs):
            start = time.perf_counter()
            result = function(*args, **kwargs)
            seconds[name] += time.perf_counter() - start
            return result

        return call

    model.collect_rollouts = timed_call("collect", model.collect_rollouts)
    model.train = timed_call("update", model.train)
    start, cpu_start = time.perf_counter(), time.process_time()
    model.learn(rl_cfg.total_timesteps)
    total, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return {
        "agent_steps_per_s": model.num_timesteps / total,
        "agent_steps_per_cpu_s": model.num_timesteps / cpu,  # steadier than wall time on a shared machine
        "env_share": timed.seconds / total,
        "inference_share": (seconds["collect"] - timed.seconds) / total,
        "update_share": seconds["update"] / total,
    }


def default_profile() -> tuple[RLConfig, PolicyConfig]:
    """The `rl` and `policy` sections of `python -m hybrid.train profile=default row=transformer_kin`."""
    from hydra import compose, initialize_config_dir

    from hybrid.config import register_configs, to_config

    register_configs()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        config = to_config(compose("config", overrides=["profile=default", "row=transformer_kin"]))
    return config.rl, config.policy


def eager_fp32(rl_cfg: RLConfig, policy_cfg: PolicyConfig) -> tuple[RLConfig, PolicyConfig]:
    """The same PPO as it ran before the lean update: SB3's loop, the nn.Transformer modules, fp32."""
    return (
        dataclasses.replace(rl_cfg, update="sb3", precision="fp32"),
        dataclasses.replace(policy_cfg, lean_forward=False),
    )


def levers(rl_cfg: RLConfig, policy_cfg: PolicyConfig) -> dict[str, tuple[RLConfig, PolicyConfig]]:
    """Each change to the eager fp32 reference alone, then the default configuration and its bf16 variant."""
    base_rl, base_policy = eager_fp32(rl_cfg, policy_cfg)
    return {
        "lean_update": (dataclasses.replace(base_rl, update="lean"), base_policy),
        "lean_forward": (base_rl, dataclasses.replace(base_policy, lean_forward=True)),
        "bf16_autocast": (dataclasses.replace(base_rl, update="lean", precision="bf16"), base_policy),
        "lean_update_forward_bf16": (
            dataclasses.replace(rl_cfg, update="lean", precision="bf16"),
            dataclasses.replace(policy_cfg, lean_forward=True),
        ),
    }


def paired_ppo(
    pool: EpisodePool, env_cfg: EnvConfig, variants: dict[str, tuple[RLConfig, PolicyConfig]], repeats: int
) -> dict[str, dict[str, float]]:
    """Every variant's PPO split, median over `repeats` rounds; each round runs every variant once, in turn."""
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in variants}
    for seed in range(repeats):
        for name, (rl_cfg, policy_cfg) in variants.items():
            runs[name].append(ppo_split(_batched(pool, env_cfg, rl_cfg, rl_cfg.num_envs), rl_cfg, seed, policy_cfg))
    return {
        name: {**{key: statistics.median(r[key] for r in done) for key in done[0]}, "repeats": repeats}
        for name, done in runs.items()
    }


def compiled_update(
    pool: EpisodePool, env_cfg: EnvConfig, rl_cfg: RLConfig, policy_cfg: PolicyConfig, repeats: int
) -> dict[str, float]:
    """The default PPO with its update's forward (`HybridPPO._evaluate`) under `torch.compile`, warm.

    One model of each keeps learning, so the compilation (in the first `learn`, timed apart) is paid once,
    as in a training run; the later `learn` calls alternate and give the steady-state rates.
    """
    models, warmup = {}, {}
    for name in ("default", "compiled"):
        model = make_model(_batched(pool, env_cfg, rl_cfg, rl_cfg.num_envs), policy_cfg, rl_cfg, 0)
        if name == "compiled":
            model._evaluate = torch.compile(model._evaluate)
        started = time.perf_counter()
        model.learn(rl_cfg.total_timesteps)
        warmup[name] = time.perf_counter() - started
        models[name] = model
    seconds: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(repeats):
        for name, model in models.items():
            started = time.perf_counter()
            model.learn(rl_cfg.total_timesteps, reset_num_timesteps=False)
            seconds[name].append(time.perf_counter() - started)
    rate = {name: rl_cfg.total_timesteps / statistics.median(times) for name, times in seconds.items()}
    return {
        "default_agent_steps_per_s": rate["default"],
        "compiled_agent_steps_per_s": rate["compiled"],
        "compiled_over_default": rate["compiled"] / rate["default"],
        "compile_warmup_seconds": warmup["compiled"] - warmup["default"],
        "repeats": repeats,
    }


def roofline(
    pool: EpisodePool, env_cfg: EnvConfig, rl_cfg: RLConfig, policy_cfg: PolicyConfig, agent_steps_per_s: float
) -> dict[str, float]:
    """The FLOPs of one `learn` of this configuration against its measured rate and the fp32 matmul ceiling."""
    model = make_model(_batched(pool, env_cfg, rl_cfg, rl_cfg.num_envs), policy_cfg, rl_cfg, 0)
    flops = count_flops(lambda: model.learn(rl_cfg.total_timesteps))
    achieved = flops * agent_steps_per_s / rl_cfg.total_timesteps / 1e9
    ceiling = matmul_gflops(5)
    return {
        "learn_gflop": flops / 1e9,
        "eager_fp32_gflops_per_s": achieved,
        "matmul_fp32_gflops_per_s": ceiling,
        "bound_over_eager": ceiling / achieved,
    }


def _every_segment(env: SubSceneVecEnv) -> None:
    """The reference: the collision term over every road-boundary segment of the slot's group."""
    env.near_boundary_start, env.near_boundary_end = env.boundary_start, env.boundary_end
    env.near_boundary_valid = env.boundary_valid


def evaluation_rollout(num_scenes: int, repeats: int) -> dict[str, float]:
    """Scenes/s of a tracker rollout over `num_scenes` scenes, near-boundary window vs every segment."""
    rl_cfg = RLConfig()
    scenes = generate_scenes(SyntheticConfig(), 20, 30, 0.1, 7, num_scenes)
    keys = ground_truth_key_positions(scenes, rl_cfg.key_steps)
    tracker = TrackerPredictor(TrackerConfig(), EnvConfig(), RewardConfig(), rl_cfg)
    window = SubSceneVecEnv._select_boundary
    seconds: dict[str, list[float]] = {"window": [], "every_segment": []}
    outputs = {}
    for _ in range(repeats):
        for name, select in (("every_segment", _every_segment), ("window", window)):
            SubSceneVecEnv._select_boundary = select
            try:
                started = time.perf_counter()
                outputs[name] = tracker.rollout(scenes, keys)
                seconds[name].append(time.perf_counter() - started)
            finally:
                SubSceneVecEnv._select_boundary = window
    near, full = outputs["window"], outputs["every_segment"]
    same = np.array_equal(near.trajectories, full.trajectories) and all(
        np.array_equal(near.reward_terms[name], full.reward_terms[name]) for name in near.reward_terms
    )
    if not same:
        raise AssertionError("the near-boundary window changed the rollout")
    window_s, every_s = statistics.median(seconds["window"]), statistics.median(seconds["every_segment"])
    return {
        "scenes": num_scenes,
        "repeats": repeats,
        "window_scenes_per_s": num_scenes / window_s,
        "every_segment_scenes_per_s": num_scenes / every_s,
        "speedup": every_s / window_s,
    }


def run(quick: bool = False) -> dict:
    default, policy_cfg = default_profile()
    configure_threads(Config().num_threads)
    env_cfg = EnvConfig()
    rl_cfg = dataclasses.replace(default, total_timesteps=(2 if quick else 8) * default.n_steps * default.num_envs)
    pool = _pool(10 if quick else 40, env_cfg, rl_cfg)
    repeats, steps = (3, 30) if quick else (5, 60)
    results: dict[str, Any] = {"pool_groups": len(pool), "pool_agents": int(pool.num_agents.sum())}
    for num_envs in (16, 256):
        batched = env_agent_steps_per_s(_batched(pool, env_cfg, rl_cfg, num_envs), steps, repeats)
        per_agent = env_agent_steps_per_s(_per_agent(pool, env_cfg, rl_cfg, num_envs), steps, repeats)
        results[f"env_{num_envs}_slots"] = {
            "batched_agent_steps_per_s": batched,
            "per_agent_agent_steps_per_s": per_agent,
            "speedup": batched / per_agent,
        }
    results["rollout"] = evaluation_rollout(*((50, 1) if quick else (250, 3)))
    results["rollout_speedup_vs_every_segment"] = results["rollout"]["speedup"]
    ppo_repeats = 1 if quick else 3
    reference = eager_fp32(rl_cfg, policy_cfg)
    variants = {"eager_fp32": reference, "batched": (rl_cfg, policy_cfg)}
    if not quick:
        variants |= levers(rl_cfg, policy_cfg)
    paired = paired_ppo(pool, env_cfg, variants, ppo_repeats)
    results["ppo_eager_fp32"], results["ppo_batched"] = paired.pop("eager_fp32"), paired.pop("batched")
    eager_rate = results["ppo_eager_fp32"]["agent_steps_per_s"]
    results["ppo_speedup_vs_eager_fp32"] = results["ppo_batched"]["agent_steps_per_s"] / eager_rate
    results["ppo_roofline"] = roofline(pool, env_cfg, *reference, eager_rate)
    results["ppo_speedup_vs_eager_fp32_cpu_time"] = (
        results["ppo_batched"]["agent_steps_per_cpu_s"] / results["ppo_eager_fp32"]["agent_steps_per_cpu_s"]
    )
    results["ppo_levers"] = {
        name: {
            "agent_steps_per_s": split["agent_steps_per_s"],
            "speedup_vs_eager_fp32": split["agent_steps_per_s"] / eager_rate,
        }
        for name, split in paired.items()
    }
    per_agent_runs = [
        ppo_split(_per_agent(pool, env_cfg, rl_cfg, rl_cfg.num_envs), rl_cfg, seed, policy_cfg)
        for seed in range(ppo_repeats)
    ]
    results["ppo_per_agent"] = {key: statistics.median(r[key] for r in per_agent_runs) for key in per_agent_runs[0]}
    results["ppo_per_agent"]["repeats"] = ppo_repeats
    fused_rl, fused_policy = reference[0], dataclasses.replace(reference[1], cpu_attention_kernel="auto")
    fused = ppo_split(_batched(pool, env_cfg, fused_rl, fused_rl.num_envs), fused_rl, 0, fused_policy)
    results["ppo_eager_fused_attention_kernel"] = fused
    if not quick:  # compiling takes longer than the whole quick suite
        results["ppo_compiled_update"] = compiled_update(pool, env_cfg, rl_cfg, policy_cfg, ppo_repeats)
    results["math_over_fused_attention_kernel"] = eager_rate / fused["agent_steps_per_s"]
    results["ppo_speedup_vs_per_agent"] = (
        results["ppo_batched"]["agent_steps_per_s"] / results["ppo_per_agent"]["agent_steps_per_s"]
    )
    results["ppo_config"] = {
        "num_envs": rl_cfg.num_envs,
        "n_steps": rl_cfg.n_steps,
        "batch_size": rl_cfg.batch_size,
        "n_epochs": rl_cfg.n_epochs,
        "total_timesteps": rl_cfg.total_timesteps,
        "update": rl_cfg.update,
        "precision": rl_cfg.precision,
        "lean_forward": policy_cfg.lean_forward,
        "threads": torch.get_num_threads(),
    }
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    print(json.dumps(run(quick=parser.parse_args().quick), indent=2))
