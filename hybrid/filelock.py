"""An exclusive lock on a file, so that processes on one machine take turns at a shared resource
(the MLflow sqlite store, a data cache, a stage output, a table row)."""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def file_lock(path: str | Path) -> Iterator[None]:
    """Hold an advisory `flock` on `path` (created if absent) for the body; the kernel releases it
    when the process dies, so a killed command never leaves a stale lock behind."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
