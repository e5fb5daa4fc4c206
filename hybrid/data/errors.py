"""One error type for bad input files, and the tally of files skipped because of it."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from hybrid.core.errors import UserError


class DataError(UserError, ValueError):
    """A data file cannot be turned into a Scene; the message names the file and the field.

    `problem` is a short category (e.g. "nan_coordinates") so that skipped files can be counted
    by kind; `detail` says where exactly (column, row, track).
    """

    exit_code = 3
    hint = "fix or remove the file, or set data.skip_invalid=true to skip bad files (counted, reported and logged)"

    def __init__(self, path: str | Path, problem: str, detail: str) -> None:
        self.path = Path(path)
        self.problem = problem
        self.detail = detail
        super().__init__(f"bad input {self.path}: {detail}")

    def __reduce__(self) -> tuple:
        # exceptions are rebuilt from their args; ours has three, so worker processes need this
        return DataError, (self.path, self.problem, self.detail)


@dataclass
class SkipReport:
    """Files left out under `skip_invalid`: how many of each problem, and every message."""

    skipped: list[tuple[str, str]] = field(default_factory=list)  # (path, message)
    problems: Counter = field(default_factory=Counter)

    def add(self, error: DataError) -> None:
        self.skipped.append((str(error.path), str(error)))
        self.problems[error.problem] += 1

    def extend(self, other: SkipReport) -> None:
        self.skipped.extend(other.skipped)
        self.problems.update(other.problems)

    def __len__(self) -> int:
        return len(self.skipped)

    def summary(self) -> str:
        if not self.skipped:
            return "no files skipped"
        by_problem = ", ".join(f"{problem}: {count}" for problem, count in sorted(self.problems.items()))
        return f"skipped {len(self.skipped)} files ({by_problem}); first: {self.skipped[0][1]}"

    def to_dict(self) -> dict:
        return {"skipped": [list(item) for item in self.skipped], "problems": dict(self.problems)}

    @staticmethod
    def from_dict(data: dict) -> SkipReport:
        return SkipReport([tuple(item) for item in data["skipped"]], Counter(data["problems"]))
