"""Config of the RL stage: policy (`conf/policy/`), env (`conf/env/`), reward (`conf/reward/`), PPO (`rl`)."""

from __future__ import annotations

from dataclasses import dataclass

from hybrid.validation import check_choice, check_range


@dataclass
class PolicyConfig:
    name: str = "transformer"  # transformer | mlp
    dim: int = 64
    num_heads: int = 4
    num_encoder_layers: int = 2
    num_decoder_layers: int = 2

    def __post_init__(self) -> None:
        check_choice("policy.name", self.name, ("transformer", "mlp"))


@dataclass
class EnvConfig:
    kinematics: bool = True  # bicycle model; false: holonomic point mass (Table 3)
    wheelbase: float = 2.8
    max_steer: float = 0.6  # rad
    max_steer_increment: float = 0.1  # rad per step
    max_speed: float = 30.0  # m/s
    max_speed_increment: float = 0.6  # m/s per step

    def __post_init__(self) -> None:
        check_range("env.wheelbase", self.wheelbase, 0.5, 10.0)


@dataclass
class RewardConfig:
    w_goal: float = 0.6
    w_smooth: float = 0.1
    w_collision: float = 0.5
    alpha: float = 0.6  # own reward vs the sub-scene mean
    goal_sigma: float = 2.0
    key_step_bonus: float = 3.0
    smooth_form: str = "penalty"  # penalty | literal (the paper's printed -N(a; 0, sigma))
    d_collision: float = 1.0

    def __post_init__(self) -> None:
        check_range("reward.alpha", self.alpha, 0.0, 1.0)
        check_choice("reward.smooth_form", self.smooth_form, ("penalty", "literal"))
        check_range("reward.key_step_bonus", self.key_step_bonus, 1.0)


@dataclass
class RLConfig:
    train_fraction: float = 0.01
    interaction_radius: float = 10.0
    total_timesteps: int = 200_000
    n_steps: int = 512
    batch_size: int = 1024
    n_epochs: int = 5
    learning_rate: float = 1e-4
    gamma: float = 0.95
    gae_lambda: float = 0.97
    clip_range: float = 0.2

    def __post_init__(self) -> None:
        check_range("rl.train_fraction", self.train_fraction, 0.0, 1.0)
        check_range("rl.gamma", self.gamma, 0.0, 1.0)
