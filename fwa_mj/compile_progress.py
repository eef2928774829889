"""The first run's compilation, said while it happens (docs/performance.md, "The kernel cache").

numba compiles the rig's kernels at their first call on a machine (and after an edit of a
kernel module) and caches them; the MuJoCo plant also builds its plugin's C library
(:mod:`fwa_mj.plants.mujoco.stepping.plugin`). That is tens of seconds on two cores, once, and
a run would otherwise sit silent through it. :func:`install` listens to numba's compile events
(``numba.core.event``, numba's public event API; numba fires them only for a kernel it does not
find in its cache) and to the rig's own compile steps (:func:`step`). At the first one it says
on its stream that the rig is compiling; with ``live`` it then redraws one line with how many
kernels are done, the one compiling now and the seconds so far. :func:`compile_seconds` is the
time this process spent compiling since :func:`install`.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TextIO

__all__ = ["install", "step", "compile_seconds", "kernel_name"]

_MIN_REDRAW_S = 0.25

_lock = threading.Lock()
_spent = 0.0                  # seconds spent compiling in this process (outermost events)
_active: _Progress | None = None
_listening = False            # numba's event listener registered (once a process)


def compile_seconds() -> float:
    """Seconds this process has spent compiling kernels (and the plugin) since
    :func:`install`."""
    with _lock:
        p = _active
        return _spent + (p.running_s() if p is not None else 0.0)


def kernel_name(dispatcher: Any) -> str:
    """A compiled function's name: its module and qualified name."""
    fn = getattr(dispatcher, "py_func", dispatcher)
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', '?')}"


class _Stderr:
    """Stands for sys.stderr, looked up at each write: the default stream is stderr as it is
    when a kernel compiles, not as it was at install (a caller may swap it and close the old
    one, as pytest's capture does per test)."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


_STDERR: Any = _Stderr()


class _Progress:
    """What is compiling and how far: kernels done, the one now, the seconds so far."""

    def __init__(self, plants: Sequence[str], stream: TextIO | None, live: bool):
        self.plants = sorted(set(plants))
        self.stream, self.live = stream, live and stream is not None
        self.depth = 0
        self.t_start: float | None = None  # the outermost compile running since
        self.elapsed = 0.0                 # seconds compiled before the running one
        self.count = 0
        self._drawn = 0.0
        self._said = False

    def running_s(self) -> float:
        return 0.0 if self.t_start is None else time.perf_counter() - self.t_start

    def begin(self, name: str) -> None:
        if self.depth == 0:
            self.t_start = time.perf_counter()
        self.depth += 1
        if not self._said:
            self._said = True
            self._write(f"fwa-mj: compiling the rig's kernels for the {' and '.join(self.plants)}"
                        f" plant on this machine, once per fwa-mj version (some tens of "
                        f"seconds; later runs load them)\n")
        self._draw(name)

    def end(self, name: str) -> float:
        """A compile ended; the seconds to add to the process's total (outermost only)."""
        self.depth -= 1
        self.count += 1
        if self.depth > 0 or self.t_start is None:
            self._draw(name)
            return 0.0
        spent = time.perf_counter() - self.t_start
        self.elapsed += spent
        self.t_start = None
        self._draw(name, force=True)
        return spent

    def _write(self, text: str) -> None:
        if self.stream is not None:
            self.stream.write(text)
            self.stream.flush()

    def _draw(self, name: str, force: bool = False) -> None:
        now = time.perf_counter()
        if not self.live or (not force and now - self._drawn < _MIN_REDRAW_S):
            return
        self._drawn = now
        short = ".".join(name.rsplit(".", 2)[-2:])[:40]
        state = f"compiling {short}" if self.depth else "done"
        self._write(f"\r  {self.count:3d} kernels compiled, {self.elapsed + self.running_s():5.1f}"
                    f" s; {state:50s}" + ("" if self.depth else "\n"))


def _on_event(is_start: bool, name: str) -> None:
    global _spent
    with _lock:
        p = _active
        if p is None:
            return
        if is_start:
            p.begin(name)
        else:
            _spent += p.end(name)


def _listen() -> None:
    """Register the one listener of numba's compile events (numba.core.event.Listener)."""
    global _listening
    if _listening:
        return
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - without numba nothing compiles
        return

    class _Listener(event.Listener):  # type: ignore[misc, name-defined]
        def on_start(self, e: Any) -> None:
            _on_event(True, kernel_name(e.data["dispatcher"]))

        def on_end(self, e: Any) -> None:
            _on_event(False, kernel_name(e.data["dispatcher"]))

    event.register("numba:compile", _Listener())
    _listening = True


def install(plants: Sequence[str], *, quiet: bool = False, live: bool = False,
            stream: TextIO | None = None) -> None:
    """Say on `stream` (default stderr) when this process compiles kernels for the flights of
    these plant kinds (once), and with live (a terminal) how far it got, on one redrawn line.
    quiet: say nothing (the time is still counted, :func:`compile_seconds`). A later call
    replaces the earlier one's settings."""
    global _active
    out = None if quiet else (stream if stream is not None else _STDERR)
    with _lock:
        _active = _Progress(list(plants), out, live)
    _listen()


@contextmanager
def step(name: str) -> Iterator[None]:
    """A compile step of the rig's own (the plugin's C library), counted and shown as numba's
    compiles are."""
    _on_event(True, name)
    try:
        yield
    finally:
        _on_event(False, name)
