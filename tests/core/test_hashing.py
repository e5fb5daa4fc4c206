"""Cache keys: one config hasher, one code hasher over computed import closures, file digests by content."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hybrid.core.hashing import FileDigests, config_hash, import_closure, project_imports
from hybrid.data.config import DataConfig
from hybrid.stages import DL_STAGE_MODULES, RL_STAGE_MODULES
from tests.cli import REPO, TINY, train_env


def test_config_hash_is_stable_and_sensitive():
    config = DataConfig()
    assert config_hash(config) == config_hash(DataConfig()) == config_hash(dataclasses.asdict(config))
    assert config_hash({"a": 1, "b": {"c": 2}}) == config_hash({"b": {"c": 2}, "a": 1})
    assert config_hash(config) != config_hash(DataConfig(seed=1))
    assert config_hash(config) != config_hash(DataConfig(num_future=29))
    assert config_hash(1, 2) != config_hash(2, 1)
    with pytest.raises(TypeError, match="stable JSON"):
        config_hash({"a": object()})


def test_closures_hold_what_each_stage_imports_and_nothing_else():
    dl, rl = set(import_closure(*DL_STAGE_MODULES)), set(import_closure(*RL_STAGE_MODULES))
    # the files a hand-written list missed: Scene, the prediction targets, the geometry helpers
    assert {"hybrid.data.scene", "hybrid.core.prediction", "hybrid.data.features", "hybrid.dl.losses"} <= dl
    assert {"hybrid.data.scene", "hybrid.data.geometry", "hybrid.rl.env", "hybrid.rl.policy"} <= rl
    assert {"hybrid", "hybrid.dl", "hybrid.data"} <= dl  # packages run their __init__ on import
    assert not any(name.startswith("hybrid.rl") for name in dl)
    assert not any(name.startswith("hybrid.dl") for name in rl)
    assert not {"hybrid.stages", "hybrid.tracking.runs", "hybrid.train"} & (dl | rl)
    # the progress bars and log filters they import shape the terminal only, not an output
    assert "hybrid.rl.progress" in rl and "hybrid.core.console" not in dl | rl | set(
        import_closure("hybrid.data.sources")
    )
    # relative imports and function-level imports count as well
    assert "hybrid.data.argoverse2" in import_closure("hybrid.data.sources")


def test_file_digests_follow_content_not_size(tmp_path: Path):
    path = tmp_path / "sequence.csv"
    path.write_text("x,y\n1,2\n")
    digests = FileDigests(tmp_path / "memo.json")
    before = digests.digest(path)
    digests.save()
    time.sleep(0.01)
    path.write_text("x,y\n1,3\n")  # the same size
    after = FileDigests(tmp_path / "memo.json").digest(path)
    assert after != before
    os.utime(path)  # touched, not changed: read again, same digest
    assert FileDigests(tmp_path / "memo.json").digest(path) == after
    folder = tmp_path / "scenario"
    folder.mkdir()
    shutil.copy(path, folder / "a.parquet")
    assert FileDigests(tmp_path / "memo.json").digest(folder) != after


def run_dl(package_root: Path, workspace: Path) -> str:
    """`stage=dl` with `package_root` on the path, so the test can edit a copy of the package."""
    command = [
        sys.executable, "-m", "hybrid.train", *TINY, "stage=dl", "trainer.max_epochs=1",
        f"hydra.run.dir={workspace / 'outputs'}", f"data.cache_dir={workspace / 'data'}",
        f"work_dir={workspace / 'stages'}", "tracking.skip_finished=false",
    ]  # fmt: skip
    env = {**train_env(f"sqlite:///{workspace / 'mlflow.db'}"), "PYTHONPATH": str(package_root)}
    result = subprocess.run(command, cwd=workspace, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout + result.stderr


@pytest.mark.slow
def test_editing_a_module_the_stage_imports_retrains_it_and_nothing_else_does(tmp_path: Path):
    package_root = tmp_path / "checkout"
    for folder in ("hybrid", "conf"):  # Hydra finds conf/ beside the package
        shutil.copytree(REPO / folder, package_root / folder, ignore=shutil.ignore_patterns("__pycache__"))
    workspace = tmp_path / "workspace"
    workspace.mkdir()

    def trained_and_cached() -> tuple[bool, bool]:
        output = run_dl(package_root, workspace)
        return "DL stage: reusing" not in output, "] - cached {" in output

    assert trained_and_cached() == (True, True)
    assert trained_and_cached() == (False, False)  # unchanged: the checkpoint and the scenes are reused
    rl_env = package_root / "hybrid" / "rl" / "env.py"
    rl_env.write_text(rl_env.read_text() + "\n# an edit the DL stage does not import\n")
    assert trained_and_cached() == (False, False)
    scene = package_root / "hybrid" / "data" / "scene.py"
    scene.write_text(scene.read_text() + "\n# an edit of the file that defines Scene\n")
    assert trained_and_cached() == (True, True)  # both the scenes and the DL stage are rebuilt


def test_imports_under_type_checking_are_not_dependencies():
    """`hybrid.rl.reward` names the env only for type hints (`if TYPE_CHECKING:`): the env depends on it, not
    the reverse, so neither the cache closures nor the layer check see a circle."""
    assert "hybrid.rl.env" not in project_imports("hybrid.rl.reward")
    assert "hybrid.rl.reward" in project_imports("hybrid.rl.env")
