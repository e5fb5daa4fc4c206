"""`DLPredictor`: the trained Transformer as a `Predictor`, and the key positions it hands to RL."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hybrid.core.console import progress
from hybrid.core.geometry import to_world
from hybrid.core.prediction import KeyPositions, Prediction
from hybrid.data.dataset import make_loader
from hybrid.data.scene import Scene
from hybrid.dl.calibration import calibrate_key_positions
from hybrid.dl.inputs import check_scenes, loader_kwargs
from hybrid.dl.module import TrajectoryModule

_MIN_STEP_FOR_HEADING = 0.05  # m per step; slower modes take the agent's current heading instead


class DLPredictor:
    """Decoder trajectories (the Laplace locations) of every agent observed at the current step."""

    name = "dl"

    def __init__(self, module: TrajectoryModule, batch_size: int = 64, num_workers: int = 0) -> None:
        self.module = module.eval()
        self.model_cfg = module.model_cfg
        self.batch_size = batch_size
        self.num_workers = num_workers

    @classmethod
    def from_checkpoint(cls, path: str | Path, batch_size: int = 64, num_workers: int = 0) -> DLPredictor:
        module = TrajectoryModule.load_from_checkpoint(str(path), map_location="cpu")
        return cls(module, batch_size, num_workers)

    def _decode(self, scenes: list[Scene], label: str = "DL prediction") -> dict[str, np.ndarray]:
        """World-frame trajectories `[N, K, F, 2]` and probabilities, with the agents' poses; a bar
        named `label` counts the batches."""
        check_scenes(scenes, self.model_cfg, "predict")
        loader = make_loader(scenes, self.batch_size, False, self.num_workers, seed=0, **loader_kwargs(self.model_cfg))
        parts: dict[str, list[np.ndarray]] = {
            k: [] for k in ("location", "probability", "origin", "heading", "scene_index", "agent_index")
        }
        device = self.module.device
        with torch.inference_mode():
            for batch in progress(loader, desc=f"{label} ({len(scenes)} scenes)", total=len(loader), unit="batch"):
                output = self.module(batch.to(device))
                parts["location"].append(output.location.cpu().numpy())
                parts["probability"].append(torch.softmax(output.logits, dim=-1).cpu().numpy())
                for name in ("origin", "heading", "scene_index", "agent_index"):
                    parts[name].append(getattr(batch, name).numpy())
        decoded = {name: np.concatenate(values) for name, values in parts.items()}
        cos, sin = np.cos(decoded["heading"]), np.sin(decoded["heading"])
        local = decoded["location"].astype(np.float64)  # [N, K, F, 2] in each agent's frame
        decoded["trajectories"] = to_world(local, cos, sin) + decoded["origin"][:, None, None]
        return decoded

    def predict(self, scenes: list[Scene]) -> Prediction:
        decoded = self._decode(scenes)
        return Prediction(
            trajectories=decoded["trajectories"].astype(np.float32),
            probabilities=decoded["probability"].astype(np.float32),
            scene_index=decoded["scene_index"].astype(np.int64),
            agent_index=decoded["agent_index"].astype(np.int64),
        )

    def key_positions(self, scenes: list[Scene]) -> tuple[KeyPositions, dict[str, float]]:
        """The trajectories at `model.key_steps`, raw and calibrated, with the calibration stats.

        The heading used to pick a lane of the right direction is the mode's direction of motion
        into the key step, or the agent's current heading where the mode barely moves.
        """
        decoded = self._decode(scenes, "DL key positions")
        steps = np.asarray(self.model_cfg.key_steps, np.int64)
        trajectories = decoded["trajectories"]  # [N, K, F, 2] world
        raw = trajectories[:, :, steps - 1]
        current = np.broadcast_to(decoded["origin"][:, None, None], (*trajectories.shape[:2], 1, 2))
        previous = np.concatenate([current, trajectories], axis=2)[:, :, steps - 1]
        motion = raw - previous
        current_heading = np.broadcast_to(decoded["heading"][:, None, None], raw.shape[:-1])
        headings = np.where(
            np.linalg.norm(motion, axis=-1) >= _MIN_STEP_FOR_HEADING,
            np.arctan2(motion[..., 1], motion[..., 0]),
            current_heading,
        )
        calibrated, stats = calibrate_key_positions(
            raw,
            headings,
            decoded["scene_index"],
            scenes,
            self.model_cfg.calibration_lane_distance,
            self.model_cfg.calibration_heading_tolerance,
        )
        key_positions = KeyPositions(
            raw=raw.astype(np.float32),
            calibrated=calibrated.astype(np.float32),
            probabilities=decoded["probability"].astype(np.float32),
            scene_index=decoded["scene_index"].astype(np.int64),
            agent_index=decoded["agent_index"].astype(np.int64),
            steps=steps,
        )
        return key_positions, stats
