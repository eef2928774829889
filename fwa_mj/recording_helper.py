"""The recording written by a forked helper process, so that importing the recording stack is
off the run's critical path (docs/design.md, "Outputs"; docs/performance.md, "Start-up").

Importing rerun and pyarrow (and the pandas that pyarrow pulls in on rerun's first
conversion) costs about 0.7 s of CPU, more than a 10 s reduced flight. :func:`start` forks
this process before the flight (`fwa-mj run` forks it before it even reads the scenario, so
that the child's imports also overlap the parent's own start-up; compare and the sweep's
``--sample`` right before the flight); the child imports the recording stack, and the rig's
components a run's pickle names, on the other core while the parent starts up and flies,
then waits. :meth:`RecordingHelper.write` sends it the finished
run (pickled through a pipe) and returns when the child has written the file with the same
:func:`fwa_mj.record.writer.write_recording` an in-process write calls, so the recording is
the same. The child never answers a signal (SIGINT and SIGTERM stay blocked in it): Ctrl-C is
the parent's, which kills the child when it gives up (a second Ctrl-C, an error), and on
Linux the kernel kills it when the parent dies (PR_SET_PDEATHSIG).

Forked only where that is safe and useful: a POSIX ``fork``, one Python thread in the parent
(a thread holding a lock at the fork would leave the child's copy locked forever), and rerun
not yet imported (its native runtime may have threads Python does not see; once imported,
there is nothing left to take off the critical path). Otherwise :func:`start` returns None and
the caller writes in its own process, as before. A child that cannot write (it died, or the
run cannot be pickled: a custom controller's telemetry) hands the write back to the caller's
process the same way (:meth:`RecordingHelper.write`). The child reads the run back
importing nothing but the rig's own modules and what it has imported already: a module the
parent imported after the fork (a custom controller's, by the user's ``--allow-code``) is
never imported a second time in the child; such a run is written by the parent.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import pickle
import signal
import sys
import threading
import time
from collections.abc import Mapping
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fwa_mj.outputs import drop_inherited_locks

if TYPE_CHECKING:
    from fwa_mj.sim import RunResult

__all__ = ["RecordingHelper", "start", "can_fork"]

_SIGNALS = {signal.SIGINT, signal.SIGTERM}
#: how long the recording may still take once SIGINT or SIGTERM arrived: a command ends
#: within 5 s of a signal (docs/design.md, "Outputs"), its set complete or not written
SIGNAL_GRACE_S = 3.0
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def can_fork() -> bool:
    """Whether :func:`start` may fork this process now (module docstring)."""
    return (hasattr(os, "fork") and hasattr(signal, "pthread_sigmask")
            and threading.active_count() == 1 and "rerun" not in sys.modules)


def _detach_std_streams() -> None:
    """The child's stdin, stdout and stderr on /dev/null: it reports to the parent through its
    pipe only, and nothing it or a process it starts prints can reach the command's output
    after the command has ended (seen: with the helper forked at the start of `fwa-mj run`,
    an interrupt in start-up left a one-frame BrokenPipeError traceback on the command's
    stderr in about one run in eight on a loaded machine, from a Python process started
    while the recording stack imported; tests/test_runs.py)."""
    with contextlib.suppress(OSError):
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(null, fd)
        if null > 2:
            os.close(null)


def _die_with_parent(parent: int) -> None:
    """Linux: SIGKILL this process when its parent dies; elsewhere the child ends when the
    parent's end of the pipe closes, once it is idle."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # it died before the request above took effect
        os._exit(0)


def _preload() -> None:
    """Import what the first write would: the writer (rerun, pyarrow, MuJoCo's model reader)
    and pandas, which pyarrow imports on rerun's first conversion (about a third of the
    first write's time); then the modules of the components' settings, which the run's
    scenario holds (reading the run back would import them after the flight when the helper
    was forked before the parent imported them): the plants and controllers, and the
    built-in estimators' settings alone (fwa_mj/estimators/settings.py: the estimators'
    own modules would import numba, some 0.1-0.2 s of CPU the recording does not need)."""
    import fwa_mj.record.writer  # noqa: F401

    with contextlib.suppress(ImportError):
        import pandas  # noqa: F401
    from fwa_mj import registry

    with contextlib.suppress(Exception):  # reading the run back says what is missing
        registry.plants(), registry.controllers()
        import fwa_mj.estimators.settings  # noqa: F401


class _RunUnpickler(pickle.Unpickler):
    """Reads the parent's run back importing only the rig's own modules (``fwa_mj`` and its
    submodules) beyond those already imported here: never a module the parent imported after
    the fork, such as a custom controller's (the user allowed it in the parent, once)."""

    def find_class(self, module: str, name: str) -> Any:
        if module not in sys.modules and module != "fwa_mj" \
                and not module.startswith("fwa_mj."):
            raise pickle.UnpicklingError(f"{module}.{name}: a module this helper has not "
                                         f"imported (the parent writes the recording)")
        return super().find_class(module, name)


def _loads(blob: bytes) -> Any:
    """The run the parent pickled (:class:`_RunUnpickler`)."""
    return _RunUnpickler(io.BytesIO(blob)).load()


def _serve(requests: Connection, replies: Connection) -> None:
    """The child: preload, then write the one run it is sent and report how it went."""
    try:
        _preload()
    except BaseException as exc:  # noqa: BLE001 - the parent writes in its own process then
        replies.send(("unusable", f"the recording stack does not import here: {exc!r}"))
        return
    try:
        blob = requests.recv_bytes()
    except EOFError:  # the parent needs no recording after all (bad input, an interrupt)
        return
    try:
        res, metrics, path, kwargs = _loads(blob)
    except BaseException as exc:  # noqa: BLE001 - a class only the parent can import
        replies.send(("unusable", f"the run cannot be read back here: {exc!r}"))
        return
    from fwa_mj.record.writer import write_recording

    try:
        out = write_recording(res, metrics, path, **kwargs)
    except BaseException as exc:  # noqa: BLE001 - the parent raises it as its own
        try:
            replies.send(("error", exc))
        except Exception:  # an exception that does not pickle: its text, as an OSError
            replies.send(("error", OSError(f"{type(exc).__name__}: {exc}")))
        return
    replies.send(("ok", str(out)))


class RecordingHelper:
    """A forked child that writes one recording (:func:`start`)."""

    def __init__(self, pid: int, requests: Connection, replies: Connection):
        self.pid = pid
        self._requests, self._replies = requests, replies
        self._ended = False

    def write(self, res: RunResult, metrics: Mapping[str, Any], path: str | Path,
              **kwargs: Any) -> Path:
        """Write the run's recording to `path` in the child, as
        :func:`fwa_mj.record.writer.write_recording` would here (same arguments, same file,
        same exceptions); where the child cannot, in this process. Ends the child."""
        try:
            try:
                blob = pickle.dumps((res, dict(metrics), Path(path), kwargs),
                                    protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # something in the run that does not pickle
                reply: tuple[str, Any] = ("unusable", "the run does not pickle")
            else:
                try:
                    self._requests.send_bytes(blob)
                    reply = self._reply(Path(path))
                except TimeoutError:
                    raise
                except (EOFError, OSError) as exc:  # the child died
                    reply = ("unusable", f"the helper process ended: {exc!r}")
        except BaseException:  # a second Ctrl-C while it writes: the caller discards the file
            self.end(kill=True)
            raise
        self.end(kill=reply[0] != "ok")
        if reply[0] == "ok":
            return Path(reply[1])
        if reply[0] == "error":
            raise reply[1]
        from fwa_mj.record.writer import write_recording

        return write_recording(res, metrics, path, **kwargs)

    def _reply(self, path: Path) -> tuple[str, Any]:
        """The child's reply; TimeoutError (an OSError naming `path`) when SIGINT or SIGTERM
        arrived more than SIGNAL_GRACE_S ago and the child has not answered yet (a full or
        stalled disk holds its file sink for the sink's own timeouts, a minute)."""
        from fwa_mj import interrupts

        while not self._replies.poll(0.1):
            since = interrupts.received_at()
            if since is not None and time.monotonic() - since > SIGNAL_GRACE_S:
                raise TimeoutError(errno.ETIMEDOUT, (
                    f"the recording was not written within {SIGNAL_GRACE_S:g} s of the "
                    f"interrupt (a full or stalled disk?)"), str(path))
        reply: tuple[str, Any] = self._replies.recv()
        return reply

    def end(self, kill: bool = True) -> None:
        """Stop the child (idempotent): closing the pipe ends an idle child; `kill` does not
        wait for it."""
        if self._ended:
            return
        self._ended = True
        self._requests.close()
        self._replies.close()
        if kill:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(self.pid, 0)


def start() -> RecordingHelper | None:
    """Fork the helper (module docstring), or None where it would not be safe."""
    if not can_fork():
        return None
    parent = os.getpid()
    req_r, req_w = os.pipe()
    rep_r, rep_w = os.pipe()
    # blocked across the fork: the child keeps them blocked for life; the parent's pending
    # ones are delivered to the parent's handlers when it unblocks below
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        pid = os.fork()
    except OSError:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        for fd in (req_r, req_w, rep_r, rep_w):
            os.close(fd)
        return None
    if pid == 0:  # the child: never returns into the caller's code
        code = 0
        try:
            for sig in _SIGNALS:
                signal.signal(sig, signal.SIG_IGN)
            os.close(req_w)
            os.close(rep_r)
            _detach_std_streams()
            drop_inherited_locks()  # a killed parent's stage must not stay locked by us
            _die_with_parent(parent)
            _serve(Connection(req_r), Connection(rep_w))
        except BaseException:  # noqa: BLE001 - the parent sees the pipe close and writes itself
            code = 1
        finally:
            os._exit(code)
    os.close(req_r)
    os.close(rep_w)
    signal.pthread_sigmask(signal.SIG_SETMASK, old)
    return RecordingHelper(pid, Connection(req_w), Connection(rep_r))
