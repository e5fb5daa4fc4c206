import numpy as np
import torch
from dl_scenes import make_scene
from lightning.pytorch.loggers import Logger

from hybrid.core import console
from hybrid.core.console import PROGRESS_ENV
from hybrid.core.geometry import to_world
from hybrid.core.prediction import KeyPositions
from hybrid.data.features import collate, featurise
from hybrid.data.scene import prediction_targets
from hybrid.dl.config import ModelConfig, TrainerConfig
from hybrid.dl.module import TrajectoryModule
from hybrid.dl.predictor import DLPredictor
from hybrid.dl.train import fit

SMALL = {"dim": 32, "num_heads": 4, "num_temporal_layers": 1, "num_global_layers": 1}


class MemoryLogger(Logger):
    """Keeps every logged metric, so a test can check what an MLFlowLogger would receive."""

    def __init__(self) -> None:
        super().__init__()
        self.metrics: list[dict[str, float]] = []

    @property
    def name(self) -> str:
        return "memory"

    @property
    def version(self) -> int:
        return 0

    def log_hyperparams(self, params, *args, **kwargs) -> None:
        pass

    def log_metrics(self, metrics, step=None) -> None:
        self.metrics.append(dict(metrics))

    def logged(self, key: str) -> list[float]:
        return [m[key] for m in self.metrics if key in m]


def test_a_few_steps_drive_the_loss_down():
    torch.manual_seed(0)
    module = TrajectoryModule.from_configs(ModelConfig(dropout=0.0, **SMALL), TrainerConfig())
    batch = collate([(i, featurise(make_scene(i, num_agents=4))) for i in range(32)])
    optimizer = torch.optim.AdamW(module.parameters(), lr=3e-3)
    losses = []
    for _ in range(30):
        loss = module.loss(batch, module(batch))["loss"]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert np.mean(losses[-3:]) < 0.6 * np.mean(losses[:3]), losses


def test_fit_logs_checkpoints_and_predicts(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(PROGRESS_ENV, "1")  # the bars, off a terminal, and at once
    monkeypatch.setattr(console, "PROGRESS_DELAY_S", 0.0)
    train = [make_scene(s, num_agents=5) for s in range(16)]
    val = [make_scene(100 + s, num_agents=5) for s in range(6)] + [make_scene(200, with_map=False)]
    logger = MemoryLogger()
    model_cfg = ModelConfig(**SMALL)
    trainer_cfg = TrainerConfig(max_epochs=2, batch_size=8)
    best = fit(train, val, model_cfg, trainer_cfg, 0, tmp_path, logger, 0, True, label="DL none/seed0")
    assert best.is_file() and (tmp_path / "checkpoints" / "last.ckpt").is_file()
    for key in ("train_loss_epoch", "val_loss", "val_minADE", "val_minFDE", "val_MR"):
        assert len(logger.logged(f"dl/{key}")) == 2, key
    assert min(logger.logged("dl/val_minFDE")) > 0
    # the row's own val_* metrics (the best checkpoint's evaluation) must not be shadowed by the last epoch's
    assert not [key for metrics in logger.metrics for key in metrics if key.startswith("val_")]

    predictor = DLPredictor.from_checkpoint(best, batch_size=4)
    assert predictor.name == "dl"
    prediction = predictor.predict(val)
    rows = sum(len(prediction_targets(s)) for s in val)
    assert prediction.trajectories.shape == (rows, 6, 30, 2)
    np.testing.assert_allclose(prediction.probabilities.sum(1), 1.0, atol=1e-5)
    for s, scene in enumerate(val):
        np.testing.assert_array_equal(prediction.agent_index[prediction.scene_index == s], prediction_targets(scene))

    key_positions, stats = predictor.key_positions(val)
    assert isinstance(key_positions, KeyPositions)
    np.testing.assert_array_equal(key_positions.steps, [10, 20, 30])
    np.testing.assert_allclose(key_positions.raw, prediction.trajectories[:, :, [9, 19, 29]], atol=1e-4)
    assert key_positions.calibrated.shape == key_positions.raw.shape
    assert {"rectified_fraction", "key_dac_raw", "key_dac_calibrated"} <= stats.keys()
    map_free = key_positions.scene_index == len(val) - 1
    np.testing.assert_array_equal(key_positions.calibrated[map_free], key_positions.raw[map_free])
    # every phase under its label, in the console's one bar style
    bars = capsys.readouterr().err
    labels = ("DL none/seed0, epoch 2/2", "DL none/seed0: validation", "DL prediction (7 scenes)")
    labels += ("DL key positions (7 scenes)",)
    for label in labels:
        assert f"{label}: 100%|" in bars, label
    assert "DataLoader 0" not in bars


def test_to_world_inverts_the_agent_frame():
    scene = make_scene(9)
    features = featurise(scene)
    cos, sin = np.cos(features.heading), np.sin(features.heading)
    world = to_world(features.future.astype(np.float64), cos, sin) + features.origin[:, None]
    truth = scene.agents.position[features.agent_index, scene.num_observed :]
    np.testing.assert_allclose(world[features.future_valid], truth[features.future_valid], atol=1e-3)
