"""Output paths that are usable, and results that are never replaced unless asked."""

from __future__ import annotations

import os
from pathlib import Path

from uavjax.errors import UsageError


def check_writable_dir(path: str | Path, what: str = "run directory") -> None:
    """UsageError unless `path` is (or can be made) a writable folder. Creates nothing: it
    checks the deepest existing ancestor."""
    path = probe = Path(path)
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise UsageError(f"{what} {path} is unusable: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"{what} {path} is unusable: {probe} is not writable")


def check_new_output(path: str | Path, overwrite: bool, names: list[str] | None = None,
                     what: str = "output folder") -> None:
    """UsageError where writing `path` (or the `names` inside it) would replace existing
    results, unless `overwrite`."""
    path = Path(path)
    check_writable_dir(path, what)
    if overwrite or not path.is_dir():
        return
    taken = ([n for n in names if (path / n).exists()] if names is not None
             else sorted(p.name for p in path.iterdir()))
    if taken:
        raise UsageError(f"{what} {path} already holds results ({', '.join(taken[:3])}"
                         f"{', ...' if len(taken) > 3 else ''}); pass --overwrite to replace "
                         "them or choose another --out")
