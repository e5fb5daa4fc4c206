"""`hybrid.predict` in process: the hybrid and ensemble rows' composition, the one-row rule, the command it names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hybrid.config import Config, StageConfig
from hybrid.core.validation import ConfigError
from hybrid.data.argoverse1 import load_av1_csv
from hybrid.dl.config import ModelConfig, TrainerConfig
from hybrid.dl.ensemble import DLEnsemble
from hybrid.dl.module import TrajectoryModule
from hybrid.dl.predictor import DLPredictor
from hybrid.eval.submission import write_leaderboard_file
from hybrid.predict import TrainedStage, predict, predictor_row, train_command
from hybrid.rl.config import EnvConfig, PolicyConfig, RewardConfig, RLConfig
from hybrid.rl.rollout import RLPredictor
from tests.av1_files import write_test_obs


def test_hybrid_row_drives_the_dl_modes_key_positions_through_the_policy(shared_data: Path, tmp_path: Path):
    files = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[:2]
    scenes = [load_av1_csv(write_test_obs(files[0], tmp_path / files[0].name), require_future=False)]
    scenes.append(load_av1_csv(files[1]))
    torch.manual_seed(0)
    model = ModelConfig(dim=16, num_heads=2, num_temporal_layers=1, num_global_layers=1)
    dl = DLPredictor(TrajectoryModule.from_configs(model, TrainerConfig()))
    rl = RLPredictor.untrained(PolicyConfig(), EnvConfig(), RewardConfig(), RLConfig())
    prediction = predict(Config(), "hybrid", TrainedStage(dl, rl, {}), scenes)
    decoded = dl.predict(scenes)
    assert prediction.trajectories.shape == decoded.trajectories.shape == (len(decoded.scene_index), 6, 30, 2)
    np.testing.assert_array_equal(prediction.probabilities, decoded.probabilities)  # the DL stage's modes
    assert np.isfinite(prediction.trajectories).all()
    assert not np.allclose(prediction.trajectories, decoded.trajectories)  # the policy drove, not the decoder
    rows = zip(prediction.scene_index, prediction.agent_index, strict=True)
    start = np.stack([scenes[s].agents.position[a, 19] for s, a in rows])
    assert np.linalg.norm(prediction.trajectories[:, :, 0] - start[:, None], axis=-1).max() < 5.0  # world frame
    contents = write_leaderboard_file(tmp_path / "hybrid.h5", "av1", prediction, scenes)
    assert contents["ids"] == [int(files[0].stem), int(files[1].stem)]


def test_ensemble_row_fuses_the_job_stage_with_its_other_members(shared_data: Path):
    files = sorted((shared_data / "av1" / "forecasting_sample").glob("*.csv"))[:2]
    scenes = [load_av1_csv(path) for path in files]
    model = ModelConfig(dim=16, num_heads=2, num_temporal_layers=1, num_global_layers=1)
    members = []
    for seed in (0, 100):
        torch.manual_seed(seed)
        members.append(DLPredictor(TrajectoryModule.from_configs(model, TrainerConfig())))
    prediction = predict(Config(), "dl_ensemble", TrainedStage(members[0], None, {}, (members[1],)), scenes)
    fused = DLEnsemble(members).predict(scenes)
    np.testing.assert_array_equal(prediction.trajectories, fused.trajectories)
    assert not np.allclose(prediction.trajectories, members[0].predict(scenes).trajectories)


def test_one_predictor_row_is_required():
    assert predictor_row(Config(stage=StageConfig(name="dl", rows=["dl"]))) == "dl"
    # row=dl_ensemble scores dl and cv beside the ensemble: the selected row is the one predicted
    ensemble = Config(stage=StageConfig(name="dl", rows=["dl", "dl_ensemble", "cv"]))
    assert predictor_row(ensemble, "dl_ensemble") == "dl_ensemble"
    for rows, selected in ((["cv", "lane_follow"], None), (["dl_spline"], "dl_spline"), (["dl", "cv"], "hybrid")):
        with pytest.raises(ConfigError, match=r"stage\.rows.*row=cv\|lane_follow\|dl\|dl_ensemble\|hybrid"):
            predictor_row(Config(stage=StageConfig(name="hybrid", rows=rows)), selected)
    with pytest.raises(ConfigError):
        predictor_row(ensemble)


def test_the_named_train_command_keeps_every_override_but_the_predict_ones():
    overrides = ["row=hybrid", "data=av1", "data.root=/data/my av1", "predict.output=x.h5", "+predict.run_id=abc"]
    assert train_command(overrides) == "python -m hybrid.train row=hybrid data=av1 'data.root=/data/my av1'"
