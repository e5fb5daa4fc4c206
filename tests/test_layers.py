"""The package's floors: no module imports from a floor above its own, no modules import each other in a circle,
and inference never imports training. Imports are read from the source (module level, in functions, relative)
by the parser that keys the caches (`hybrid.core.hashing.project_imports`), so nothing is imported to check.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hybrid.core import hashing

# module (and everything under it) -> (floor, room): a module imports from lower floors and from its own room only
ROOMS = {
    "hybrid.core": (0, "core"),  # and the package itself, `hybrid`: its __init__ holds the version
    "hybrid.data": (1, "data"),
    "hybrid.dl": (2, "dl"),  # dl and rl share a floor and never import each other
    "hybrid.rl": (2, "rl"),
    "hybrid.eval": (3, "eval"),
    "hybrid.tracking": (4, "tracking"),
    "hybrid.stages": (5, "stages"),
    "hybrid.config": (5, "stages"),  # the root config gathers every room's config section
    "hybrid.imitation_rows": (5, "stages"),  # rows registered with hybrid.stages from their own module
    "hybrid.ensemble_rows": (5, "stages"),
    # the entry points compose the root config, so they stand above everything, wherever their file lies
    "hybrid.train": (6, "entry"),
    "hybrid.report": (6, "entry"),
    "hybrid.predict": (6, "entry"),
    "hybrid.imitate": (6, "entry"),
    "hybrid.data.prepare": (6, "entry"),
    "hybrid.runtime": (6, "entry"),  # the thread count each entry point sets once
}
INFERENCE_AND_TRAINING = [("hybrid.dl.predictor", "hybrid.dl.train"), ("hybrid.rl.rollout", "hybrid.rl.ppo")]


def package_modules() -> list[str]:
    modules = []
    for path in sorted(hashing.PACKAGE_ROOT.rglob("*.py")):
        parts = path.relative_to(hashing.PACKAGE_ROOT.parent).with_suffix("").parts
        modules.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return modules


def imports() -> dict[str, set[str]]:
    return {module: set(hashing.project_imports(module)) - {module} for module in package_modules()}


def room(module: str) -> tuple[int, str]:
    if module == "hybrid":
        return ROOMS["hybrid.core"]
    owners = [prefix for prefix in ROOMS if module == prefix or module.startswith(f"{prefix}.")]
    if not owners:
        raise KeyError(f"{module} has no floor: add it (or the package above it) to ROOMS in tests/test_layers.py")
    return ROOMS[max(owners, key=len)]


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Each import of a module from another room on its own floor or above."""
    found = []
    for module, imported in sorted(graph.items()):
        floor, own = room(module)
        for target in sorted(imported):
            target_floor, target_room = room(target)
            if target_room != own and target_floor >= floor:
                found.append(f"{module} ({own}, floor {floor}) imports {target} ({target_room}, floor {target_floor})")
    return found


def circles(graph: dict[str, set[str]]) -> list[str]:
    """Each circle a depth-first walk of the import graph closes, as `a -> b -> a`."""
    state: dict[str, str] = {}  # "open" while on the current path, "done" once every path from it is explored
    found: list[str] = []

    def visit(module: str, path: list[str]) -> None:
        state[module] = "open"
        for target in sorted(graph.get(module, ())):
            if state.get(target) == "open":
                found.append(" -> ".join([*path[path.index(target) :], target]))
            elif target not in state:
                visit(target, [*path, target])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    return found


def test_no_module_imports_from_a_higher_floor_or_a_neighbouring_room():
    assert not upward_imports(imports()), "\n".join(upward_imports(imports()))


def test_no_modules_import_each_other_in_a_circle():
    assert not circles(imports()), "\n".join(circles(imports()))


@pytest.mark.parametrize(("inference", "training"), INFERENCE_AND_TRAINING)
def test_inference_never_imports_training(inference: str, training: str):
    assert training not in hashing.import_closure(inference)


def test_every_module_is_read():
    graph = imports()
    assert {"hybrid", "hybrid.core.prediction", "hybrid.data.synthetic.generate", "hybrid.train"} <= set(graph)
    assert "hybrid.data.synthetic.generate" in graph["hybrid.data.describe"]  # a module-level import
    assert "hybrid.dl.train" in graph["hybrid.stages"]  # a function-level import


def test_a_relative_upward_import_in_a_function_and_the_circle_it_closes_are_caught(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    package = tmp_path / "hybrid"
    for folder in (package / "data", package / "eval"):
        folder.mkdir(parents=True)
        (folder / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "data" / "scene.py").write_text("def score():\n    from ..eval import metrics\n")
    (package / "eval" / "metrics.py").write_text("from hybrid.data.scene import score\n")
    monkeypatch.setattr(hashing, "PACKAGE_ROOT", package)
    graph = imports()
    assert upward_imports(graph) == [
        "hybrid.data.scene (data, floor 1) imports hybrid.eval (eval, floor 3)",
        "hybrid.data.scene (data, floor 1) imports hybrid.eval.metrics (eval, floor 3)",
    ]
    assert circles(graph) == ["hybrid.data.scene -> hybrid.eval.metrics -> hybrid.data.scene"]
