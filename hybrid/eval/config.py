"""Thresholds of the metrics (`eval`)."""

from __future__ import annotations

from dataclasses import dataclass

from hybrid.validation import check_choice, check_range


@dataclass
class EvalConfig:
    miss_threshold: float = 2.0  # m, MR
    collision_distance: float = 1.0  # m, scene collision rate
    max_curvature: float = 0.3  # 1/m, kinematic feasibility
    max_acceleration: float = 8.0  # m/s^2, kinematic feasibility
    min_curvature_speed: float = 1.0  # m/s, below this the heading is noise and curvature is not checked
    velocity_window: int = 5  # observed steps the starting velocity of the feasibility check is fitted over
    dac_agents: str = "focal"  # focal (the leaderboard: focal agent, every mode) | all; DAC_all is logged either way

    def __post_init__(self) -> None:
        check_range("eval.miss_threshold", self.miss_threshold, 0.0)
        check_range("eval.collision_distance", self.collision_distance, 0.0)
        check_range("eval.max_curvature", self.max_curvature, 0.0)
        check_range("eval.max_acceleration", self.max_acceleration, 0.0)
        check_range("eval.min_curvature_speed", self.min_curvature_speed, 0.0)
        check_range("eval.velocity_window", self.velocity_window, 1)
        check_choice("eval.dac_agents", self.dac_agents, ("all", "focal"))
