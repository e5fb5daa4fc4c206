"""A row's key hashes the code the row runs (`hybrid.stages.register_row`): traced here, row by row, on tiny jobs
of the hybrid and the RL stage, so that a row calling into a module it does not declare fails here rather than
be copied after an edit that changes its result."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import pytest

from hybrid import ensemble_rows, imitation_rows
from hybrid.core import hashing
from hybrid.rl.imitation import ImitationConfig
from hybrid.stages import ROW_MODULES, ROWS, SCORING_MODULES
from tests.cli import REPO, TINY_RL, run_in_process

# the DAgger rows a shipped config can name: one per policy of conf/policy/ (a test's toy policy registers its own)
SHIPPED_DAGGER_ROWS = {imitation_rows.dagger_row_name(path.stem) for path in (REPO / "conf" / "policy").glob("*.yaml")}


def test_a_row_runs_no_project_code_outside_its_key(tmp_path: Path, sqlite_uri: str, monkeypatch: pytest.MonkeyPatch):
    """Every project function a row calls is in a module its key hashes: a row that called into a module it
    does not declare (`hybrid.stages.register_row`) would be reused after an edit that changes its result."""
    package = str(hashing.PACKAGE_ROOT)
    called: dict[str, set[str]] = {}

    def traced(kind: str, method):
        def run_row(runner) -> None:
            modules = called.setdefault(kind, set())

            def profile(frame, event, _arg) -> None:
                filename = frame.f_code.co_filename
                if event == "call" and filename.startswith(package):
                    modules.add(module_name(Path(filename)))

            sys.setprofile(profile)
            threading.setprofile(profile)
            try:
                method(runner)
            finally:
                sys.setprofile(None)
                threading.setprofile(None)

        return run_row

    imitation_rows.register_rows()
    ensemble_rows.register_rows()
    for kind, method in ROWS.items():
        monkeypatch.setitem(ROWS._entries, kind, traced(kind, method))
    monkeypatch.setattr(imitation_rows, "DAGGER_CONFIG", ImitationConfig(rounds=2, epochs=1))
    run_in_process(tmp_path / "hybrid", sqlite_uri, "stage=hybrid", "trainer.max_epochs=1", *TINY_RL)
    run_in_process(tmp_path / "rl", sqlite_uri, "stage=rl", "policy.action=residual", *TINY_RL)
    run_in_process(tmp_path / "ensemble", sqlite_uri, f"row={ensemble_rows.ROW}", "trainer.max_epochs=1")
    for row in sorted(SHIPPED_DAGGER_ROWS):
        run_in_process(tmp_path / row, sqlite_uri, "stage=rl", f"row={row}", f"stage.rows=[{row}]", *TINY_RL)
    toy_rows = {kind for kind in ROWS.names() if kind.endswith("_kin_dagger")} - SHIPPED_DAGGER_ROWS
    assert set(called) == set(ROWS.names()) - toy_rows
    for kind, modules in called.items():
        keyed = set(hashing.import_closure(*SCORING_MODULES, *ROW_MODULES[kind])) | {"hybrid.stages"}
        keyed |= hashing.PRESENTATION_MODULES  # they shape the terminal only: no key hashes them
        assert modules <= keyed, (kind, sorted(modules - keyed))


def module_name(path: Path) -> str:
    parts = path.relative_to(hashing.PACKAGE_ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
