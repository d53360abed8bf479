"""Output paths checked before any work starts: a run must not compute for minutes and
then fail to write its results (``--json`` naming a directory, ``--plots`` naming a file,
a parent that is a file or not writable)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output(option: str, value: Any, kind: str) -> Path:
    """``value`` as a path a ``kind`` ("file" or "dir") can be written to, else
    ValueError naming ``option``. Nothing is created."""
    if not isinstance(value, str | os.PathLike) or not str(value):
        raise ValueError(f"{option} must be a path, got {value!r}")
    path = Path(value)
    if kind == "file":
        if path.is_dir():
            raise ValueError(f"{option} {str(path)!r} is a directory; give a file name")
        if str(value).endswith(("/", os.sep)):
            raise ValueError(f"{option} {str(path)!r} names a directory; give a file name")
    elif path.exists() and not path.is_dir():
        raise ValueError(f"{option} {str(path)!r} is an existing file; give a directory")
    base = path if path.exists() else _nearest_existing(path.parent if kind == "file"
                                                         else path)
    if not base.is_dir() and base != path:
        raise ValueError(f"{option} {str(path)!r}: {str(base)!r} is a file, not a directory")
    target = base if base.is_dir() else base.parent
    if not os.access(target, os.W_OK | os.X_OK) or (path.exists() and not os.access(
            path, os.W_OK)):
        raise ValueError(f"{option} {str(path)!r} is not writable")
    return path


OUTPUT_OPTIONS = {"json": ("--json", "file"), "csv": ("--csv", "file"),
                  "plot": ("--plot", "file"), "plots": ("--plots", "dir")}
"""argparse destinations that name outputs, with their flag and kind."""


def check_output_args(args: Any, dirs: tuple[str, ...] = ()) -> None:
    """Check every output destination set in an argparse namespace (:data:`OUTPUT_OPTIONS`,
    plus ``out``: a directory for the commands in ``dirs``, else a file)."""
    command = getattr(args, "command", None)
    for dest, (flag, kind) in OUTPUT_OPTIONS.items():
        value = getattr(args, dest, None)
        if value is not None and not isinstance(value, bool):
            check_output(flag, value, kind)
    out = getattr(args, "out", None)
    if isinstance(out, str | os.PathLike):
        check_output("--out", out, "dir" if command in dirs else "file")
