"""Opening a recording in the Rerun viewer (:func:`view_recording`), or saying how to open it
where no viewer can be started; :func:`rerun_command` finds the `rerun` CLI of the installed
rerun-sdk."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

__all__ = ["rerun_command", "view_recording"]


def rerun_command() -> list[str]:
    """argv prefix that runs the `rerun` CLI shipped with the installed rerun-sdk.

    The bundled binary itself when found: `python -m rerun_cli` drops the binary's exit code.
    """
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return [override]
    try:
        import rerun_cli
    except ImportError:
        rerun_cli = None
    if rerun_cli is not None:
        exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32"
                                                 else "rerun")
        if exe.is_file():
            return [str(exe)]
    found = shutil.which("rerun")
    return [found] if found else [sys.executable, "-m", "rerun"]


def _how_to_open(path: Path, why: str) -> str:
    return (f"fwa-mj: {why}.\n"
            f"  Open the recording on a machine with a display:   rerun {path}\n"
            f"  or serve it to a web browser from here:           rerun --web-viewer {path}\n"
            f"  (then open the printed http://... address, e.g. through an SSH tunnel)")


def view_recording(path: Path) -> int:
    """Open `path` in the Rerun viewer and wait for it to close.

    Exit codes: 0 viewer closed normally, 2 no such file, 1 no viewer could be opened (no
    display, or the viewer failed to start: how to open the file is printed instead), 130
    interrupted.
    """
    path = Path(path)
    if not path.is_file():
        why = "is a folder, not a recording" if path.is_dir() else "no such file"
        print(f"fwa-mj: {path}: {why}", file=sys.stderr)
        return 2
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                  or os.environ.get("WAYLAND_DISPLAY")):
        print(_how_to_open(path, "no display here (DISPLAY and WAYLAND_DISPLAY are unset)"),
              file=sys.stderr)
        return 1
    cmd = [*rerun_command(), str(path)]
    try:
        rc = subprocess.call(cmd)
    except OSError as exc:
        print(_how_to_open(path, f"could not start the viewer {cmd[0]}: {exc}"),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    if rc != 0:
        print(_how_to_open(path, f"the viewer exited with status {rc}"), file=sys.stderr)
        return 1
    return 0
