"""Writing results safely: atomic files, no silent overwrite, output folders checked up front.

Every file the rig writes goes through :func:`atomic_write_bytes`: a temporary file in the same
folder, flushed and fsynced, then renamed over the target, so a reader never sees half a file
and an interrupted write leaves the previous file intact.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

__all__ = ["OutputError", "atomic_write_bytes", "atomic_write_text", "atomic_write_json",
           "check_output_dir", "check_targets", "run_stem"]


class OutputError(ValueError):
    """An output location the rig refuses to use (bad input: exit code 2)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp's private 0600 is not wanted


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, _FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n")


def check_output_dir(out: Path, create: bool) -> Path:
    """The output folder, created when `create` (the default `runs/`), else required to exist;
    checked writable before any long work starts."""
    out = Path(out)
    if not out.exists():
        if not create:
            raise OutputError(f"{out}: output folder does not exist (create it, or omit --out "
                              f"to use runs/)")
        try:
            out.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(f"{out}: cannot create the output folder: {exc}") from exc
    if not out.is_dir():
        raise OutputError(f"{out}: not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".fwa-mj-write-test.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{out}: output folder is not writable: {exc}") from exc
    return out


def check_targets(targets: Iterable[Path], force: bool, inputs: Iterable[Path] = ()) -> None:
    """Refuse to overwrite existing results without force, or any input file ever."""
    resolved_inputs = {Path(p).resolve() for p in inputs}
    for t in targets:
        if Path(t).resolve() in resolved_inputs:
            raise OutputError(f"{t}: output path is the scenario file itself; choose another "
                              f"--out")
    existing = [str(t) for t in targets if Path(t).exists()]
    if existing and not force:
        raise OutputError("results exist already (use --force to overwrite): "
                          + ", ".join(existing))


def run_stem(scenario: str, plant: str, controller: str) -> str:
    """Base name of a run's files: <scenario>-<plant>-<controller>."""
    return f"{scenario}-{plant}-{controller}"
