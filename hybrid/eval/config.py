"""Thresholds of the metrics (`eval`)."""

from __future__ import annotations

from dataclasses import dataclass

from hybrid.core.validation import check_choice, check_range


@dataclass
class EvalConfig:
    miss_threshold: float = 2.0  # m, MR
    collision_distance: float = 1.0  # m, scene collision rate
    max_curvature: float = 0.3  # 1/m, kinematic feasibility
    # m/s^2, kinematic feasibility: about 1 g, what a passenger car's tyres give (the synthetic drivers brake at up
    # to 9 m/s^2; with 8 the noise-free ground truth itself failed 6% of the time)
    max_acceleration: float = 9.8
    min_curvature_speed: float = 2.0  # m/s, below this the heading is noise and curvature is not checked
    # steps the feasibility check differences positions over (0.5 s at 10 Hz): observation noise of 0.05 m
    # differenced at one step is ~12 m/s^2 of acceleration noise; over 5 steps ~0.5 m/s^2
    feasibility_stride: int = 5
    dac_agents: str = "focal"  # focal (the leaderboard: focal agent, every mode) | all; DAC_all is logged either way

    def __post_init__(self) -> None:
        check_range("eval.miss_threshold", self.miss_threshold, 0.0)
        check_range("eval.collision_distance", self.collision_distance, 0.0)
        check_range("eval.max_curvature", self.max_curvature, 0.0)
        check_range("eval.max_acceleration", self.max_acceleration, 0.0)
        check_range("eval.min_curvature_speed", self.min_curvature_speed, 0.0)
        check_range("eval.feasibility_stride", self.feasibility_stride, 1, 100)
        check_choice("eval.dac_agents", self.dac_agents, ("all", "focal"))
