"""Leaderboard files: av2's own reader accepts the parquet, and the h5 has argoverse-api's exact layout."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from hybrid.core.prediction import Prediction
from hybrid.core.validation import ConfigError
from hybrid.data.argoverse1 import load_av1_csv
from hybrid.data.errors import DataError
from hybrid.eval.baselines import ConstantVelocityPredictor
from hybrid.eval.submission import check_leaderboard, write_leaderboard_file
from tests.av1_files import write_test_obs


def _av1_scenes(shared_data: Path, tmp_path: Path):
    files = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))
    observed_only = write_test_obs(files[0], tmp_path / files[0].name)
    return [load_av1_csv(observed_only, require_future=False)] + [load_av1_csv(path) for path in files[1:]]


def _skewed(prediction: Prediction) -> Prediction:
    """The same trajectories with unequal probabilities per agent, as a learned predictor gives."""
    weights = (
        np.arange(1, prediction.num_modes + 1, dtype=np.float32) + np.arange(len(prediction.probabilities))[:, None]
    )
    return Prediction(
        prediction.trajectories, weights / weights.sum(1, keepdims=True), prediction.scene_index, prediction.agent_index
    )


def test_av1_h5_has_the_argoverse_api_layout(shared_data: Path, tmp_path: Path):
    scenes = _av1_scenes(shared_data, tmp_path)
    prediction = _skewed(ConstantVelocityPredictor(num_modes=6).predict(scenes))
    path = tmp_path / "out" / "av1.h5"
    contents = write_leaderboard_file(path, "av1", prediction, scenes)
    assert contents["ids"] == [int(scene.scene_id) for scene in scenes] and contents["count"] == len(scenes)
    with h5py.File(path, "r") as file:
        assert list(file) == ["argoverse_forecasting"]
        dataset = file["argoverse_forecasting"]
        assert (dataset.dtype, dataset.compression, dataset.compression_opts) == (np.float64, "gzip", 9)
        table = dataset[:]
    assert table.shape == (len(scenes) * 6 * 30, 4)
    per_sequence = table.reshape(len(scenes), 6, 30, 4)
    for s, scene in enumerate(scenes):
        row = int(np.flatnonzero((prediction.scene_index == s) & (prediction.agent_index == 0))[0])
        assert (per_sequence[s, :, :, 0] == int(scene.scene_id)).all()
        np.testing.assert_array_equal(per_sequence[s, :, :, 1:3], prediction.trajectories[row])  # world frame
        probabilities = per_sequence[s, :, :, 3]
        assert (probabilities == probabilities[:, :1]).all()  # one probability per mode, on each of its rows
        np.testing.assert_allclose(probabilities[:, 0], prediction.probabilities[row], rtol=1e-6)
        assert np.isclose(probabilities[:, 0].sum(), 1.0, rtol=0, atol=1e-12)
    current = scenes[0].agents.position[0, 19]
    assert np.linalg.norm(per_sequence[0, 0, 0, 1:3] - current) < 5.0  # the first step starts where the AGENT is


def test_av2_parquet_is_read_back_by_av2s_challenge_submission(shared_data: Path, tmp_path: Path):
    pytest.importorskip("av2")
    from av2.datasets.motion_forecasting.eval.submission import ChallengeSubmission

    from hybrid.data.argoverse2 import load_av2_scenario

    scenes = [load_av2_scenario(d) for d in sorted((shared_data / "av2" / "forecasting").iterdir())]
    prediction = _skewed(ConstantVelocityPredictor(num_modes=6).predict(scenes))
    path = tmp_path / "av2.parquet"
    contents = write_leaderboard_file(path, "av2", prediction, scenes)
    submission = ChallengeSubmission.from_parquet(path)
    assert sorted(submission.predictions) == sorted(scene.scene_id for scene in scenes) == sorted(contents["ids"])
    for s, scene in enumerate(scenes):
        probabilities, trajectories = submission.predictions[scene.scene_id]
        scored = sorted(str(i) for i in scene.agents.id[scene.agents.scored])
        assert sorted(trajectories) == scored == contents["tracks"][scene.scene_id] and len(scored) >= 1
        assert all(t.shape == (6, 60, 2) for t in trajectories.values())
        focal_row = int(np.flatnonzero((prediction.scene_index == s) & (prediction.agent_index == 0))[0])
        np.testing.assert_allclose(np.sort(probabilities), np.sort(prediction.probabilities[focal_row]), rtol=1e-6)
        # read back in descending probability, the focal track's modes are the predicted ones
        order = np.argsort(-prediction.probabilities[focal_row])
        focal_id = str(scene.agents.id[0])
        np.testing.assert_allclose(trajectories[focal_id], prediction.trajectories[focal_row][order], atol=1e-4)


@pytest.mark.parametrize(
    ("source", "output", "modes", "future", "named"),
    [
        ("av1", "out.h5", 5, 30, "model.num_modes' = 5"),
        ("av2", "out.parquet", 6, 30, "data.num_future' = 30"),
        ("av1", "out.parquet", 6, 30, "must end in .h5"),
        ("av2", None, 6, 60, "predict.output"),
        ("synthetic", "out.h5", 6, 30, "data.name"),
    ],
)
def test_a_file_that_cannot_be_a_submission_fails_naming_the_key(source, output, modes, future, named):
    with pytest.raises(ConfigError, match="config key") as caught:
        check_leaderboard(source, output, modes, future, "model.num_modes")
    assert named in str(caught.value)


def test_a_prediction_with_the_wrong_k_writes_nothing(shared_data: Path, tmp_path: Path):
    scenes = _av1_scenes(shared_data, tmp_path)
    with pytest.raises(ValueError, match="5 modes"):
        write_leaderboard_file(
            tmp_path / "av1.h5", "av1", ConstantVelocityPredictor(num_modes=5).predict(scenes), scenes
        )
    assert not list(tmp_path.glob("*.h5*"))


def test_an_av1_file_not_named_by_its_sequence_id_is_a_data_error_naming_it(shared_data: Path, tmp_path: Path):
    source = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[0]
    renamed = tmp_path / "sequence_a.csv"
    renamed.write_bytes(source.read_bytes())
    scenes = [load_av1_csv(renamed)]
    with pytest.raises(DataError, match="integer sequence id") as caught:
        write_leaderboard_file(
            tmp_path / "av1.h5", "av1", ConstantVelocityPredictor(num_modes=6).predict(scenes), scenes
        )
    assert caught.value.path == renamed and not (tmp_path / "av1.h5").exists()
