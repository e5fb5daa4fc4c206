"""Config of the RL stage: policy (`conf/policy/`), env (`conf/env/`), reward (`conf/reward/`), PPO (`rl`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hybrid.core.validation import ConfigError, check_choice, check_range


@dataclass
class PolicyConfig:
    name: str = "transformer"  # a policy registered in hybrid.rl.policy.POLICIES: transformer | mlp
    dim: int = 64
    num_heads: int = 4
    num_encoder_layers: int = 2
    num_decoder_layers: int = 2
    feedforward_dim: int = 128  # width of the Transformer's pointwise feed-forward blocks
    lane_tokens: str = "lane"  # lane: nodes max-pooled per lane into one token | node: one token per node
    # what the policy attends to (Transformer: K/V; MLP: its input groups): lanes (the paper's K/V: the lane
    # nodes of the sub-scene) | lanes_agents (our variant: the lanes and the other agents of the group)
    context: str = "lanes"
    cpu_attention_kernel: str = "math"  # math | auto (PyTorch's own dispatch, the fused flash kernel); GPUs: auto
    # true: the Transformer's layers run through a short functional forward (hybrid/rl/policy.py; the same math,
    # less Python per layer); false: nn.TransformerEncoder/Decoder (and cpu_attention_kernel) as they are
    lean_forward: bool = True
    net_arch: list[int] = field(default_factory=lambda: [64, 64])  # actor and critic MLP heads (SB3 net_arch)
    # initial log std of the Gaussian action: std 0.37 of the bound; SB3's 0 (std 1) explores so wildly that
    # the smoothness and boundary penalties swamp the goal term early in a CPU-sized training
    log_std_init: float = -1.0
    # direct: the action is the (steering, speed) increment itself (the paper's) | residual: a bounded correction
    # added to the tracker's action (hybrid/rl/tracker.py, `tracker.*`) on the path the goal reward scores
    # (README "Deviations"); needs env.kinematics=true
    action: str = "direct"
    residual_scale: float = 0.3  # residual: the correction's bound, as a share of the env's action bounds

    def __post_init__(self) -> None:
        check_choice("policy.action", self.action, ("direct", "residual"))
        check_range("policy.residual_scale", self.residual_scale, 0.0, 2.0)
        check_range("policy.dim", self.dim, 8, 1024)
        check_range("policy.num_heads", self.num_heads, 1, self.dim)
        if self.dim % self.num_heads:
            raise ConfigError(f"config key 'policy.num_heads' = {self.num_heads} must divide policy.dim = {self.dim}")
        check_range("policy.num_encoder_layers", self.num_encoder_layers, 0, 16)
        check_range("policy.num_decoder_layers", self.num_decoder_layers, 1, 16)
        check_range("policy.feedforward_dim", self.feedforward_dim, 8, 8192)
        check_choice("policy.lane_tokens", self.lane_tokens, ("lane", "node"))
        check_choice("policy.context", self.context, ("lanes", "lanes_agents"))
        check_choice("policy.cpu_attention_kernel", self.cpu_attention_kernel, ("math", "auto"))
        check_range("policy.log_std_init", self.log_std_init, -5.0, 2.0)
        for width in self.net_arch:
            check_range("policy.net_arch[*]", width, 1, 8192)


@dataclass
class EnvConfig:
    kinematics: bool = True  # bicycle model; false: holonomic point mass (Table 3)
    wheelbase: float = 2.8
    # rad: tan(0.69) / 2.8 m = 0.295 1/m, inside eval.max_curvature (0.3)
    max_steer: float = 0.69
    max_steer_increment: float = 0.1  # rad per step
    max_speed: float = 30.0  # m/s
    # m/s per step: 9 m/s^2 at 10 Hz, the synthetic drivers' hardest braking, inside eval.max_acceleration (9.8);
    # 0.6 (6 m/s^2) could not follow 20% of the focal futures
    max_speed_increment: float = 0.9
    max_agents: int = 8  # agent slots of the observation (a larger group shows each agent its nearest mates)
    # agents per simulated group: sub-scenes are merged up to this size (README "Deviations": 8, the observation's
    # size, split 54% of the paper's sub-scene member pairs over groups that never see each other)
    max_group_agents: int = 64
    points_per_lane: int = 8  # lane nodes kept per lane (evenly resampled from the scene's P points)
    max_lanes: int = 8  # lanes per agent observation (nearest to the agent's start and key positions first)
    max_group_lanes: int = 64  # lanes kept per simulated group (nearest to its members first): kerbs and observations
    position_scale: float = 30.0  # m, divides every position in the observation
    # steps ahead (1 = the next step) at which the time-aware target path is shown in the motion state, in the
    # agent's frame; [1] is the single next-step centre, more steps let the policy see where the path goes
    lookahead_steps: list[int] = field(default_factory=lambda: [1])

    def __post_init__(self) -> None:
        check_range("env.wheelbase", self.wheelbase, 0.5, 10.0)
        check_range("env.max_steer", self.max_steer, 0.01, 1.5)
        check_range("env.max_steer_increment", self.max_steer_increment, 1e-4, self.max_steer)
        check_range("env.max_speed", self.max_speed, 0.1, 100.0)
        check_range("env.max_speed_increment", self.max_speed_increment, 1e-3, self.max_speed)
        check_range("env.max_agents", self.max_agents, 1, 256)
        check_range("env.max_group_agents", self.max_group_agents, self.max_agents, 1024)
        check_range("env.points_per_lane", self.points_per_lane, 2, 256)
        check_range("env.max_lanes", self.max_lanes, 1, 1024)
        check_range("env.max_group_lanes", self.max_group_lanes, self.max_lanes, 4096)
        check_range("env.position_scale", self.position_scale, 1.0, 1000.0)
        if not self.lookahead_steps or any(
            b <= a for a, b in zip(self.lookahead_steps[:-1], self.lookahead_steps[1:], strict=True)
        ):
            raise ConfigError(f"config key 'env.lookahead_steps' = {self.lookahead_steps} must be increasing")
        for offset in self.lookahead_steps:
            check_range("env.lookahead_steps[*]", offset, 1, 1000)


@dataclass
class TrackerConfig:
    """The non-learned reference `tracker` (hybrid/rl/tracker.py): pure pursuit + proportional speed control."""

    lookahead_steps: int = 6  # the pure-pursuit point is the key path's position this many steps ahead
    min_lookahead: float = 2.0  # m, the lookahead distance never shrinks below this (slow agents)
    speed_gain: float = 4.0  # 1/s, extra speed per metre of along-track lag behind the key path
    # m/s^2, the steering never asks more of the tyres than this (v² tan δ / L)
    max_lateral_acceleration: float = 4.0
    # m/s^2, longitudinal and lateral together (a friction circle), inside eval.max_acceleration (9.8): with the
    # env's curvature bound inside eval.max_curvature, tracked trajectories are feasible by construction
    max_acceleration: float = 9.0

    def __post_init__(self) -> None:
        check_range("tracker.lookahead_steps", self.lookahead_steps, 1, 1000)
        check_range("tracker.min_lookahead", self.min_lookahead, 0.1, 100.0)
        check_range("tracker.speed_gain", self.speed_gain, 0.0, 100.0)
        check_range("tracker.max_acceleration", self.max_acceleration, 0.1, 100.0)
        check_range("tracker.max_lateral_acceleration", self.max_lateral_acceleration, 0.1, self.max_acceleration)


@dataclass
class RewardConfig:
    # weight of each reward term, by its name in hybrid/rl/reward.py `TERMS` (the paper's w1, w2, w3), added in
    # this order; presets and overrides merge into it (`+reward.weights.<name>=w` adds one, `~reward.weights.<name>`
    # drops one)
    weights: dict[str, float] = field(default_factory=lambda: {"goal": 0.6, "smooth": 0.1, "collision": 0.5})
    alpha: float = 0.6  # own reward vs the sub-scene mean (our choice: the paper gives α only in words)
    # m, heat-map width, our choice (the paper prints a standard normal): the time-aware centre starts on the agent,
    # so it can be narrow (goal_form=key, the paper's form, needs ~5 m to shape the first steps toward a key 10 m away)
    goal_sigma: float = 2.0
    key_step_bonus: float = 3.0
    # interpolated (heat around the timed start → key path, linear in time, README "Deviations") | spline (the
    # same, on a cubic spline in time from the start state through the keys) | key (the paper's as printed: heat
    # around the current key at every step)
    goal_form: str = "interpolated"
    smooth_form: str = "penalty"  # penalty | literal (the paper's printed -N(a; 0, sigma))
    smooth_sigma_accel: float = 2.0  # m/s^2, scale of the longitudinal-acceleration term
    smooth_sigma_steer: float = 0.05  # rad, scale of the front-wheel-angle-increment term
    d_collision: float = 1.0  # m, minimum distance to another agent or to the road boundary

    def __post_init__(self) -> None:
        if not self.weights:
            raise ConfigError("config key 'reward.weights' needs at least one reward term")
        for name, weight in self.weights.items():  # the names are checked against the registered terms by
            check_range(f"reward.weights.{name}", weight, 0.0)  # `hybrid.config.to_config` (rl/reward.py imports this)
        check_range("reward.alpha", self.alpha, 0.0, 1.0)
        check_range("reward.goal_sigma", self.goal_sigma, 1e-3)
        check_range("reward.key_step_bonus", self.key_step_bonus, 1.0)
        check_choice("reward.goal_form", self.goal_form, ("key", "interpolated", "spline"))
        check_choice("reward.smooth_form", self.smooth_form, ("penalty", "literal"))
        check_range("reward.smooth_sigma_accel", self.smooth_sigma_accel, 1e-4)
        check_range("reward.smooth_sigma_steer", self.smooth_sigma_steer, 1e-5)
        check_range("reward.d_collision", self.d_collision, 0.0)


@dataclass
class RLConfig:
    train_fraction: float = 0.01
    interaction_radius: float = 10.0  # m, between key positions of the same step
    lane_radius: float = 3.0  # m, a position farther than this from every centerline has no lane
    lane_heading_tolerance: float = 90.0  # degrees, a lane counts when its direction is this close
    # 1-based future steps of the goals: model.key_steps, referenced by conf/config.yaml (stage=hybrid needs both equal)
    key_steps: list[int] = field(default_factory=lambda: [10, 20, 30])
    num_envs: int = 16  # simultaneously simulated agents (buffer = n_steps * num_envs; paper 512 * 16)
    total_timesteps: int = 200_000
    n_steps: int = 512
    batch_size: int = 1024
    n_epochs: int = 5
    learning_rate: float = 1e-4
    gamma: float = 0.95
    gae_lambda: float = 0.97
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    device: str = "cpu"  # torch device of PPO training and of the rollouts (cpu, cuda, cuda:1, ...)
    # lean: our own minibatch loop over tensors made once per rollout (same math as SB3's) | sb3: SB3's PPO.train
    update: str = "lean"
    precision: str = "fp32"  # fp32 | bf16 (autocast of the update's forward pass; README "Deviations")
    # agent-steps between deterministic rollouts of the current policy on a fixed val subset (metric
    # checkpoint_val_minADE); 0 turns them off
    checkpoint_eval_every: int = 10_000
    checkpoint_eval_scenes: int = 50  # the first val scenes (the split's own order: the same for every seed)
    # the first val scenes the untrained policy is scored on (split val_untrained, the "beats its own
    # initialisation" checks); None: all of them
    untrained_eval_scenes: int | None = None

    def __post_init__(self) -> None:
        check_range("rl.train_fraction", self.train_fraction, 0.0, 1.0)
        check_range("rl.interaction_radius", self.interaction_radius, 0.0)
        check_range("rl.lane_radius", self.lane_radius, 0.0)
        check_range("rl.lane_heading_tolerance", self.lane_heading_tolerance, 0.0, 180.0)
        if not self.key_steps:
            raise ConfigError("config key 'rl.key_steps' needs at least one future step")
        if any(b <= a for a, b in zip(self.key_steps[:-1], self.key_steps[1:], strict=True)) or self.key_steps[0] < 1:
            raise ConfigError(f"config key 'rl.key_steps' = {self.key_steps} must be increasing and >= 1")
        check_range("rl.num_envs", self.num_envs, 1, 65536)
        check_range("rl.total_timesteps", self.total_timesteps, 1)
        check_range("rl.n_steps", self.n_steps, 1)
        check_range("rl.batch_size", self.batch_size, 2)
        check_range("rl.n_epochs", self.n_epochs, 1, 100)
        check_range("rl.learning_rate", self.learning_rate, 0.0, 1.0)
        check_range("rl.gamma", self.gamma, 0.0, 1.0)
        check_range("rl.gae_lambda", self.gae_lambda, 0.0, 1.0)
        check_range("rl.clip_range", self.clip_range, 0.0, 1.0)
        check_range("rl.ent_coef", self.ent_coef, 0.0)
        check_range("rl.vf_coef", self.vf_coef, 0.0)
        check_range("rl.max_grad_norm", self.max_grad_norm, 0.0)
        if not self.device or self.device.split(":")[0] not in ("cpu", "cuda", "mps", "xpu"):
            raise ConfigError(f"config key 'rl.device' = {self.device!r} must be a torch device (cpu, cuda, cuda:N)")
        check_choice("rl.update", self.update, ("lean", "sb3"))
        check_choice("rl.precision", self.precision, ("fp32", "bf16"))
        if self.precision != "fp32" and self.update == "sb3":
            raise ConfigError(
                "config key 'rl.precision' = 'bf16' needs rl.update = 'lean' (SB3's loop has no autocast)"
            )
        check_range("rl.checkpoint_eval_every", self.checkpoint_eval_every, 0)
        check_range("rl.checkpoint_eval_scenes", self.checkpoint_eval_scenes, 1)
        if self.untrained_eval_scenes is not None:
            check_range("rl.untrained_eval_scenes", self.untrained_eval_scenes, 1)
