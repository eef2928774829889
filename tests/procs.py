"""Helpers for tests that drive `fwa-mj` as a separate process."""

from __future__ import annotations

import os
import subprocess
import threading

#: the environment that makes a run print its progress line on a pipe (not a terminal)
PROGRESS = {**os.environ, "FWA_MJ_PROGRESS": "1"}


def wait_for(proc: subprocess.Popen[bytes], text: bytes, timeout_s: float) -> bytearray:
    """Read proc's stderr (in a thread, to its end) until `text` appears. Returns the buffer,
    which keeps filling until the process closes its stderr."""
    got = bytearray()
    seen = threading.Event()

    def pump() -> None:
        assert proc.stderr is not None
        while chunk := os.read(proc.stderr.fileno(), 4096):
            got.extend(chunk)
            if text in got:
                seen.set()
        seen.set()

    threading.Thread(target=pump, daemon=True).start()
    assert seen.wait(timeout_s) and text in got, bytes(got)
    return got
