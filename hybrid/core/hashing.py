"""The one config hasher and the one code hasher behind every cache key (data cache, stage outputs, rows).

A cached output is only as fresh as its key: the code part hashes the source of every project module that
the producer's entry modules import, found by reading their import statements (function-level ones included),
so that no hand-written list of folders can miss a file such as the one defining `Scene`.
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
from pathlib import Path

from hybrid.core.files import atomic_write

PACKAGE = "hybrid"
PACKAGE_ROOT = Path(__file__).resolve().parents[1]
# modules that only shape the terminal (log filters, progress bars): editing them changes no output, so
# they are left out of every closure rather than rebuild the data cache and retrain both stages
PRESENTATION_MODULES = frozenset({"hybrid.core.console"})


def config_hash(*sections: object) -> str:
    """sha256 of config sections (dataclasses, mappings, plain values) in a stable JSON form."""
    payload = [_plain(section) for section in sections]
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()


def _plain(section: object) -> object:
    return (
        dataclasses.asdict(section) if dataclasses.is_dataclass(section) and not isinstance(section, type) else section
    )


def _json_default(value: object) -> object:
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"config value {value!r} of type {type(value).__name__} has no stable JSON form")


class FileDigests:
    """sha256 of input files by content, remembered by (path, size, mtime) in a JSON memo, so a same-size edit
    changes the digest while an unchanged file is read only once across runs."""

    def __init__(self, memo_path: Path) -> None:
        self.memo_path = memo_path
        try:
            self.memo: dict[str, list] = json.loads(memo_path.read_text())
        except (OSError, ValueError):
            self.memo = {}
        self.changed = False

    def digest(self, path: Path) -> str:
        """Of a file, or of a folder's files (an AV2 scenario folder) with their names."""
        if path.is_dir():
            digest = hashlib.sha256()
            for child in sorted(p for p in path.iterdir() if p.is_file()):
                digest.update(child.name.encode() + b"\0" + self.digest(child).encode())
            return digest.hexdigest()
        stat = path.stat()
        key, seen = str(path.resolve()), [stat.st_size, stat.st_mtime_ns]
        remembered = self.memo.get(key)
        if remembered is not None and remembered[:2] == seen:
            return remembered[2]
        value = hashlib.sha256(path.read_bytes()).hexdigest()
        self.memo[key] = [*seen, value]
        self.changed = True
        return value

    def save(self) -> None:
        if self.changed:
            self.memo_path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(self.memo_path, json.dumps(self.memo, sort_keys=True).encode())
            self.changed = False


def code_hash(*entry_modules: str) -> str:
    """sha256 of the source of every project module that `entry_modules` import, directly or not."""
    digest = hashlib.sha256()
    for module in import_closure(*entry_modules):
        path = module_path(module)
        digest.update(module.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def import_closure(*entry_modules: str) -> list[str]:
    """The entry modules and every project module they import, with the packages above each, sorted
    (without `PRESENTATION_MODULES`)."""
    seen: set[str] = set()
    pending = list(entry_modules)
    while pending:
        module = pending.pop()
        if module in seen or module in PRESENTATION_MODULES:
            continue
        seen.add(module)
        pending.extend(_parents(module))
        pending.extend(project_imports(module))
    return sorted(seen)


def module_path(module: str) -> Path:
    parts = module.split(".")
    if parts[0] != PACKAGE:
        raise ValueError(f"{module} is not a module of {PACKAGE}")
    base = PACKAGE_ROOT.joinpath(*parts[1:])
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    raise ValueError(f"module {module} has no source under {PACKAGE_ROOT}")


def _parents(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:end]) for end in range(1, len(parts))]


def project_imports(module: str) -> tuple[str, ...]:
    """The project modules `module` imports anywhere in its source (module level, in functions, relative),
    except under `if TYPE_CHECKING:`: those never run, so they change no output and close no import circle."""
    path = module_path(module)
    is_package = path.name == "__init__.py"
    found: list[str] = []
    for node in _runtime_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(module, node.module, node.level, is_package)
            found.append(base)
            found += [f"{base}.{alias.name}" for alias in node.names]  # `from pkg import submodule`
    return tuple(name for name in found if _is_project_module(name))


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node of `tree` outside the bodies of `if TYPE_CHECKING:` blocks (their `else` still runs)."""
    nodes, pending = [], [tree]
    while pending:
        node = pending.pop()
        nodes.append(node)
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            pending.extend(node.orelse)
        else:
            pending.extend(ast.iter_child_nodes(node))
    return nodes


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _absolute(module: str, name: str | None, level: int, is_package: bool) -> str:
    if level == 0:
        return name or ""
    parts = module.split(".")
    anchor = parts if is_package else parts[:-1]
    anchor = anchor[: len(anchor) - (level - 1)]
    return ".".join([*anchor, *([name] if name else [])])


def _is_project_module(name: str) -> bool:
    if name != PACKAGE and not name.startswith(f"{PACKAGE}."):
        return False
    try:
        module_path(name)
    except ValueError:  # a class or function imported from a module, not a module
        return False
    return True
