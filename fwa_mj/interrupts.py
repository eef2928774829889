"""Ctrl-C and SIGTERM in the `fwa-mj` command: noticed whatever code they land in.

A signal handler that raises KeyboardInterrupt is not enough on its own, because Python runs
the handler inside whatever C code next checks for signals, and some C code swallows what the
handler raises: it clears the exception, or prints it with PyErr_Print (through
sys.excepthook) or as "unraisable" (through sys.unraisablehook), and carries on. A fresh-clone
CI run met exactly that: a SIGTERM during start-up printed a one-frame KeyboardInterrupt
traceback and the 600 s flight then ran to its end with exit 0. Other C code installs its own
SIGINT handler for a while (OSQP during every solve, see
fwa_mj/control/ladrc_mpc/mpc.py, `_OsqpQp.solve`), so Python never hears of a Ctrl-C that
lands there at the wrong instant.

So the handler first *records* the signal, then raises; the command checks the record at its
checkpoints (the flight's stop flag starts set if a signal came during start-up, and the
command's exit code becomes 130 if one came at any time), and the hooks keep a swallowed
KeyboardInterrupt's traceback off the user's screen. docs/design.md, "Outputs".
"""

from __future__ import annotations

import signal
import sys
import time
from types import FrameType, TracebackType
from typing import Any

__all__ = ["install", "on_signal", "note", "received", "received_at", "take", "installed"]

_received = False
_received_at: float | None = None  # time.monotonic() of the first since the last take()
_installed = False


def note() -> None:
    """Record that SIGINT or SIGTERM arrived (for handlers that do not raise)."""
    global _received, _received_at
    _received = True
    if _received_at is None:
        _received_at = time.monotonic()


def received_at() -> float | None:
    """time.monotonic() when the first signal since the last take() arrived, or None: what
    bounds the time a command may still take to end (docs/design.md, "Outputs")."""
    return _received_at


def received() -> bool:
    """Whether a signal arrived since the last take()."""
    return _received


def take() -> bool:
    """Whether a signal arrived, and forget it (the command has answered it)."""
    global _received, _received_at
    was, _received, _received_at = _received, False, None
    return was


def on_signal(signum: int, frame: FrameType | None) -> None:
    """The command's handler outside a flight: record, then raise KeyboardInterrupt."""
    note()
    raise KeyboardInterrupt


def _quiet_excepthook(previous: Any) -> Any:
    def hook(exc_type: type[BaseException], exc: BaseException,
             tb: TracebackType | None) -> None:
        if issubclass(exc_type, KeyboardInterrupt) and _received:
            return  # a signal some C code caught and printed: the command reports it itself
        previous(exc_type, exc, tb)
    return hook


def _quiet_unraisablehook(previous: Any) -> Any:
    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _received:
            return
        previous(unraisable)
    return hook


def install() -> None:
    """SIGINT and SIGTERM go to on_signal; a swallowed KeyboardInterrupt prints nothing.

    Idempotent; the record of a signal is kept (take() clears it)."""
    global _installed
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if not _installed:
        sys.excepthook = _quiet_excepthook(sys.excepthook)
        sys.unraisablehook = _quiet_unraisablehook(sys.unraisablehook)
        _installed = True


def installed() -> bool:
    """Whether this process's Ctrl-C is the command's: then C code that installs its own
    SIGINT handler runs with SIGINT blocked, so that the signal waits for Python's handler
    (elsewhere that C code's own report is all a caller has, and blocking would cost two
    system calls for nothing)."""
    return _installed
