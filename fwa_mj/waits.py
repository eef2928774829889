"""Waits before a flight can fly: the flapping mode's wrench map built in its virtual wind
tunnel (docs/performance.md, "The waits before a first flight, each said"; the first compile
of the kernels and of the MuJoCo plugin says itself, fwa_mj/compile_progress.py). Each says what it
is and how far it has come to whoever listens (the command line draws a line on stderr); the
wall time spent in them is kept, so that a flight's time-left estimate counts only the
flight's own periods.

A wait counts its work in units that cost about the same each (the map: physics steps of the
wind tunnel), so the time left, the time per unit so far times the units left, is an honest
estimate; a wait with nothing to count runs against its measured duration."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

__all__ = ["WaitStatus", "Wait", "listening", "add_listener", "waited_s"]

#: a running wait tells its listeners at most this often (its start and end always)
TELL_EVERY_S = 0.25


@dataclass(frozen=True)
class WaitStatus:
    """Where a wait stands: `done` of `total` units of work (`unit`) in `elapsed_s`."""

    what: str
    done: float
    total: float
    unit: str
    elapsed_s: float
    finished: bool = False
    #: a wait with no units to count (total 0): how long it took when measured
    expected_s: float | None = None

    def left_s(self) -> float | None:
        """The time left at the rate so far (None before the first unit is done); for a
        wait without units, the measured duration less the time so far."""
        if self.finished:
            return 0.0
        if self.total <= 0:
            return None if self.expected_s is None \
                else max(self.expected_s - self.elapsed_s, 0.0)
        if self.done <= 0:
            return None
        return self.elapsed_s / self.done * max(self.total - self.done, 0.0)

    def line(self) -> str:
        """One line for a terminal: what, how far, how long so far and the time left."""
        if self.finished:
            return f"{self.what}: done in {self.elapsed_s:.1f} s"
        if self.total <= 0:
            took = f" (about {self.expected_s:.0f} s on two busy cores)" \
                if self.expected_s is not None else ""
            return f"{self.what}: {self.elapsed_s:.1f} s{took}"
        pct = 100.0 * self.done / self.total
        left = self.left_s()
        eta = f", {left:.0f} s left" if left is not None else ""
        return (f"{self.what}: {pct:.0f} % of {self.total:.0f} {self.unit}, "
                f"{self.elapsed_s:.0f} s{eta}")


Listener = Callable[[WaitStatus], None]
_listeners: list[Listener] = []
_depth = 0  # waits running inside each other (the map's tunnel compiles kernels) count once
_waited = 0.0


@contextmanager
def listening(listener: Listener) -> Iterator[None]:
    """Call `listener` with each wait's status (its start, about every
    :data:`TELL_EVERY_S` while it runs, and its end) inside this block."""
    _listeners.append(listener)
    try:
        yield
    finally:
        _listeners.remove(listener)


def _tell_all(status: WaitStatus) -> None:
    for listener in list(_listeners):
        listener(status)


def add_listener(listener: Listener) -> None:
    """Call `listener` with each wait's status from now on in this process (the command
    line's line on stderr)."""
    if listener not in _listeners:
        _listeners.append(listener)


def waited_s() -> float:
    """Wall time spent in waits so far in this process (outermost waits only)."""
    return _waited + sum(w.elapsed() for w in _running if w.outermost)


_running: list[Wait] = []


class Wait:
    """A wait of `total` units of work: ``with Wait(what, total, unit) as w: ... w.advance()``."""

    def __init__(self, what: str, total: float, unit: str, expected_s: float | None = None):
        self.what, self.total, self.unit = what, float(total), unit
        self.expected_s = expected_s
        self.done = 0.0
        self.outermost = False
        self._t0 = self._told = 0.0
        self._end: float | None = None

    def elapsed(self) -> float:
        end = self._end if self._end is not None else time.perf_counter()
        return end - self._t0

    def status(self, finished: bool = False) -> WaitStatus:
        return WaitStatus(self.what, self.done, self.total, self.unit, self.elapsed(),
                          finished, self.expected_s)

    def _tell(self, finished: bool = False) -> None:
        self._told = time.perf_counter()
        _tell_all(self.status(finished))

    def advance(self, units: float = 1.0) -> None:
        self.done += units
        if time.perf_counter() - self._told >= TELL_EVERY_S:
            self._tell()

    def _begin(self) -> None:
        """Start the clock and say so."""
        self._t0 = time.perf_counter()
        self._tell()
        if self.total <= 0:  # nothing to count (one call into a compiler): the clock ticks
            threading.Thread(target=self._tick, daemon=True).start()

    def _tick(self) -> None:
        while self._end is None:
            time.sleep(2 * TELL_EVERY_S)
            if self._end is None:
                self._tell()

    def __enter__(self) -> Wait:
        global _depth
        self.outermost = _depth == 0
        _depth += 1
        _running.append(self)
        self._begin()
        return self

    def __exit__(self, *exc: object) -> None:
        global _depth, _waited
        self._end = time.perf_counter()
        _depth -= 1
        _running.remove(self)
        if self.outermost:
            _waited += self.elapsed()
        if exc[0] is None:  # a wait that raised says nothing more: the error follows
            self._tell(finished=True)
