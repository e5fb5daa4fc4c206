"""Leaderboard files from a `Prediction`, in each benchmark's official layout, written atomically.

- Argoverse 1 (argoverse-api's `generate_forecasting_h5`): one float64 dataset `argoverse_forecasting`,
  gzip level 9, of rows (sequence id, x, y, probability). Per sequence of the AGENT: K = 6 modes of
  30 steps, mode after mode, each row carrying its mode's probability; a sequence's 6 sum to 1.
- Argoverse 2 (av2's own `ChallengeSubmission`, serialised by its `to_parquet`): per scenario, K = 6
  trajectories of 60 steps for the focal and every scored track, and one probability per world.
  World r is joint sample r (`hybrid.core.prediction.joint_samples`: every track's rank-r mode by probability, the
  pairing the RL rollout simulates and the collision rate scores), with its probability by
  `joint_probabilities` (the focal track's rank-r probability).

Coordinates are the world (city) frame the predictions are in.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from hybrid.core.files import atomic_write
from hybrid.core.prediction import Prediction, joint_probabilities, joint_samples
from hybrid.core.validation import ConfigError
from hybrid.data.errors import DataError
from hybrid.data.scene import Scene

LEADERBOARD_MODES = 6
LEADERBOARD_FUTURE = {"av1": 30, "av2": 60}
FILE_SUFFIX = {"av1": ".h5", "av2": ".parquet"}
AV1_DATASET = "argoverse_forecasting"


def check_leaderboard(source: str, output: str | None, num_modes: int, num_future: int, modes_key: str) -> None:
    """Fail before any work when the file cannot be a valid submission, naming the config key."""
    if source not in FILE_SUFFIX:
        raise ConfigError(f"config key 'data.name' = {source!r}: leaderboard files exist for {sorted(FILE_SUFFIX)}")
    if not output:
        raise ConfigError(f"config key 'predict.output' must name the {FILE_SUFFIX[source]} file to write")
    if Path(output).suffix != FILE_SUFFIX[source]:
        raise ConfigError(f"config key 'predict.output' = {output!r} must end in {FILE_SUFFIX[source]} for {source}")
    if num_modes != LEADERBOARD_MODES:
        raise ConfigError(
            f"config key '{modes_key}' = {num_modes}: the {source} leaderboard takes exactly {LEADERBOARD_MODES} modes"
        )
    if num_future != LEADERBOARD_FUTURE[source]:
        raise ConfigError(
            f"config key 'data.num_future' = {num_future}: the {source} leaderboard scores "
            f"{LEADERBOARD_FUTURE[source]} future steps"
        )


def write_leaderboard_file(path: str | Path, source: str, prediction: Prediction, scenes: list[Scene]) -> dict:
    """Write the file for `source` (av1: h5, av2: parquet); returns what it holds, for the run's manifest."""
    if prediction.num_modes != LEADERBOARD_MODES:
        raise ValueError(f"the prediction has {prediction.num_modes} modes; leaderboards take {LEADERBOARD_MODES}")
    if prediction.trajectories.shape[2] != LEADERBOARD_FUTURE[source]:
        raise ValueError(
            f"the prediction covers {prediction.trajectories.shape[2]} steps; {source} scores "
            f"{LEADERBOARD_FUTURE[source]}"
        )
    writer = {"av1": _av1_h5, "av2": _av2_parquet}[source]
    data, contents = writer(prediction, scenes)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, data)
    return contents


def _rows_of_agents(prediction: Prediction, scenes: list[Scene], wanted: str) -> list[dict[str, int]]:
    """Per scene, prediction row of each agent whose `wanted` flag (focal / scored) is set; every one must have one."""
    rows: list[dict[str, int]] = [{} for _ in scenes]
    for row, (s, a) in enumerate(zip(prediction.scene_index.tolist(), prediction.agent_index.tolist(), strict=True)):
        if getattr(scenes[s].agents, wanted)[a]:
            rows[s][a] = row
    for scene, found in zip(scenes, rows, strict=True):
        missing = set(np.flatnonzero(getattr(scene.agents, wanted)).tolist()) - set(found)
        if missing:
            ids = [str(scene.agents.id[a]) for a in sorted(missing)]
            raise DataError(
                scene.metadata.get("file", scene.scene_id),
                "unpredictable_track",
                f"{wanted} track(s) {ids} have no state at the current step, so nothing predicts them",
            )
    return rows


def _normalised(probabilities: np.ndarray) -> np.ndarray:
    """float64 probabilities that sum to 1 over the modes (float32 softmax sums drift by ~1e-7)."""
    probabilities = probabilities.astype(np.float64)
    return probabilities / probabilities.sum(axis=-1, keepdims=True)


def _av1_h5(prediction: Prediction, scenes: list[Scene]) -> tuple[bytes, dict]:
    import h5py

    ids = []
    for scene in scenes:
        if not scene.scene_id.isdigit():
            raise DataError(
                scene.metadata.get("file", scene.scene_id),
                "bad_sequence_id",
                f"the file name {scene.scene_id!r} must be the integer sequence id (the h5 keys every row by it)",
            )
        ids.append(int(scene.scene_id))
    focal = np.array([next(iter(found.values())) for found in _rows_of_agents(prediction, scenes, "focal")])
    trajectories = prediction.trajectories[focal]  # [S, K, F, 2]
    table = np.empty((*trajectories.shape[:3], 4), np.float64)
    table[..., 0] = np.asarray(ids, np.float64)[:, None, None]
    table[..., 1:3] = trajectories.astype(np.float32)  # argoverse-api stores float32 coordinates
    table[..., 3] = _normalised(prediction.probabilities[focal])[:, :, None]
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as file:
        file.create_dataset(AV1_DATASET, data=table.reshape(-1, 4), compression="gzip", compression_opts=9)
    return buffer.getvalue(), {"format": "argoverse1_h5", "ids": ids, "count": len(ids)}


def _av2_parquet(prediction: Prediction, scenes: list[Scene]) -> tuple[bytes, dict]:
    # imported on use: av2 is the optional extra that data=av2 needs anyway
    from av2.datasets.motion_forecasting.eval.submission import ChallengeSubmission

    focal = _rows_of_agents(prediction, scenes, "focal")
    scored = _rows_of_agents(prediction, scenes, "scored")  # the focal track is scored too
    predictions, tracks = {}, {}
    for scene, focal_rows, scored_rows in zip(scenes, focal, scored, strict=True):
        rows = np.array([focal_rows[a] for a in sorted(focal_rows)] + list(scored_rows.values()), np.int64)
        is_focal = np.arange(len(rows)) < len(focal_rows)
        probabilities = _normalised(joint_probabilities(prediction.probabilities[rows], is_focal))
        joint = joint_samples(prediction.trajectories[rows], prediction.probabilities[rows])
        trajectories = {
            str(scene.agents.id[a]): joint[len(focal_rows) + i].astype(np.float64) for i, a in enumerate(scored_rows)
        }
        predictions[scene.scene_id] = (probabilities, trajectories)
        tracks[scene.scene_id] = sorted(trajectories)
    buffer = io.BytesIO()
    ChallengeSubmission(predictions).to_parquet(buffer)  # validates shapes and probabilities first
    contents = {
        "format": "av2_challenge_parquet",
        "ids": list(predictions),
        "count": len(predictions),
        "num_tracks": sum(len(t) for t in tracks.values()),
        "tracks": tracks,
    }
    return buffer.getvalue(), contents
