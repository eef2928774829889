"""Writing results safely: every set of files appears at once or not at all (docs/design.md,
"Outputs").

Every file the rig writes goes through :func:`atomic_write_bytes`: a temporary file in the same
folder, flushed and fsynced, then renamed over the target, so a reader never sees half a file.
A run's files (metrics, manifest, recording) are one *set*, written into a staging folder first
and then moved into place in one step:

- :class:`RunFolder` (no ``--out``): a new folder ``runs/<label>-<UTC time>-<token>/``, staged
  as ``runs/.stage-...`` and renamed into place whole; ``runs/latest`` then points at it (a
  symlink, or a one-line text file naming the folder where symlinks cannot be made). A stage
  left by a killed run is removed by the next run with a message.
- :class:`FileSet` (an explicit ``--out DIR``): today's file names in DIR. The set is staged in
  ``DIR/.fwa-mj-stage-*/``; the commit moves the old set's files aside (metrics first), moves
  the new ones in (metrics last) and deletes the old set, with SIGINT/SIGTERM blocked. So a
  ``*.metrics.json`` in DIR always belongs to a complete set of one run. A commit cut short by
  SIGKILL is finished by the next fwa-mj that writes to DIR.
- :class:`DirLock`: an ``fcntl.flock`` on ``DIR/.fwa-mj.lock`` held while a command writes into
  DIR; a second writer is refused (exit 2). The file is removed on release; the kernel drops
  the lock on every exit path, a SIGKILL included (then the empty file stays, harmless).

Names that become file names are checked by :func:`name_problem` at load, and every path is
confirmed inside its folder by :func:`inside` before anything is written. No lock file, stage
or result is opened through a link (``O_NOFOLLOW``; ``O_EXCL`` for a fresh one); a result's
place holding anything but a regular file of the user's (a folder, a link, another user's
file) is refused even with ``--force`` (:func:`not_ours`); and only stages this user's fwa-mj
made (a real folder of the user's under a stage's exact name) are removed or recovered
(:func:`own_folder`), so no command deletes what it did not write.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import secrets
import shutil
import signal
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = ["OutputError", "atomic_write_bytes", "atomic_write_text", "atomic_write_json",
           "check_output_dir", "check_targets", "run_stem", "name_problem", "inside",
           "DirLock", "RunFolder", "FileSet", "latest_folder", "point_latest", "write_error",
           "signals_held", "clean_stale_stages", "recover_sets", "drop_inherited_locks",
           "SAFE_NAME_CHARS", "MAX_NAME_CHARS", "LATEST", "LOCK_NAME", "not_ours",
           "own_folder"]

#: names that become file names: this alphabet, no leading dot, at most this many characters
SAFE_NAME_CHARS = "A-Za-z0-9._-"
MAX_NAME_CHARS = 100
_SAFE_NAME = re.compile(f"[{SAFE_NAME_CHARS}]+")
#: the pointer at the newest run folder, and the lock file of a folder being written
LATEST = "latest"
LOCK_NAME = ".fwa-mj.lock"
_RUN_STAGE = ".stage-"
_SET_STAGE = ".fwa-mj-stage-"
_COMMITTING = "committing.json"
#: a run folder's label: a name plus plant and controller (file names stay below 255 bytes)
_MAX_LABEL_CHARS = 200
#: a stage whose lock is free is left alone this long after its creation (its owner creates
#: the lock first and takes it within microseconds; the grace covers that window)
_STALE_GRACE_S = 5.0


class OutputError(ValueError):
    """An output location the rig refuses to use, or cannot write (exit code 2)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp's private 0600 is not wanted


def _note(text: str) -> None:
    print(f"fwa-mj: {text}", file=sys.stderr)


def name_problem(name: str, max_chars: int = MAX_NAME_CHARS) -> str | None:
    """Why `name` (a scenario's or sweep's) cannot start a file name, or None when it can:
    only ``[A-Za-z0-9._-]``, no leading dot, at most `max_chars` characters (so no name
    reaches outside the output folder, hides itself or overflows a file name)."""
    if not name:
        return "expected a non-empty name"
    if len(name) > max_chars:
        return f"expected at most {max_chars} characters, got {len(name)}"
    if name.startswith("."):
        return f"expected a name that does not start with '.', got {name!r}"
    if not _SAFE_NAME.fullmatch(name):
        bad = sorted({c for c in name if not _SAFE_NAME.fullmatch(c)})
        return (f"expected only the characters {SAFE_NAME_CHARS} (it becomes a file name), "
                f"got {name!r} with {', '.join(repr(c) for c in bad)}")
    return None


def inside(folder: Path, name: str) -> Path:
    """folder/name, confirmed (after resolving every link and '..') to lie directly inside
    `folder`; OutputError otherwise."""
    target = Path(folder) / name
    if target.resolve().parent != Path(folder).resolve():
        raise OutputError(f"{target}: output path leaves the output folder {folder}; refused")
    return target


def write_error(path: Path, exc: BaseException) -> OutputError:
    """The one-line error for a write that failed (disk full, permissions, I/O)."""
    what = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    hint = " (the disk is full)" if isinstance(exc, OSError) and exc.errno == errno.ENOSPC \
        else ""
    return OutputError(f"{path}: cannot write: {what}{hint}")


def atomic_write_bytes(path: Path, data: bytes, *, mode: int | None = None) -> None:
    """Write `data` to `path` whole or not at all: a temporary file in the same folder,
    flushed and fsynced, renamed over `path` (a link there is replaced, never followed).
    `mode`: the file's permissions (default: what open() gives under the umask)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, _FILE_MODE if mode is None else mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(path)  # a failed write names the file it was for
        raise


def atomic_write_text(path: Path, text: str, *, mode: int | None = None) -> None:
    atomic_write_bytes(path, text.encode("utf-8"), mode=mode)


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
        try:  # exist_ok: another command started at the same moment may create it first
            out.mkdir(parents=True, exist_ok=True)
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


def not_ours(path: Path) -> str | None:
    """Why the existing `path` is not a file fwa-mj may replace (a folder, a link, a device,
    another user's file), or None for a regular file of the user's (what the rig writes)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(st.st_mode):
        return "a symbolic link"
    if stat.S_ISDIR(st.st_mode):
        return "a folder"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return "another user's file"
    return None


def check_targets(targets: Iterable[Path], force: bool, inputs: Iterable[Path] = ()) -> None:
    """Refuse to overwrite existing results without force, or any input file ever; with
    force, refuse anything but a regular file of the user's where a result goes (a folder or
    a link named like a result is not the rig's to delete or follow)."""
    targets = list(targets)
    resolved_inputs = {Path(p).resolve() for p in inputs}
    for t in targets:
        if Path(t).resolve() in resolved_inputs:
            raise OutputError(f"{t}: output path is the scenario file itself; choose another "
                              f"--out")
    for t in targets:
        why = not_ours(Path(t))
        if why is not None:
            raise OutputError(f"{t}: {why} where fwa-mj would write a result; it replaces only "
                              f"regular files of yours (results it wrote), so move it away or "
                              f"choose another --out")
    existing = [str(t) for t in targets if os.path.lexists(t)]
    if existing and not force:
        raise OutputError("results exist already (use --force to overwrite): "
                          + ", ".join(existing))


def run_stem(scenario: str, plant: str, controller: str) -> str:
    """Base name of a run's files: <scenario>-<plant>-<controller>."""
    return f"{scenario}-{plant}-{controller}"


# ------------------------------------------------------------------------------ signals


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back (blocked, then delivered on exit) in the main thread: for
    the few renames of a commit, which must not stop half-way."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


# ------------------------------------------------------------------------------ locks


#: the lock fds this process took, by fd: (st_dev, st_ino) of the file, so that a forked child
#: closes its copies and only those (see drop_inherited_locks)
_LOCK_FDS: dict[int, tuple[int, int]] = {}


#: a lock, stage or result path is opened without following a link planted there
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def _try_flock(path: Path, *, create: bool, fresh: bool = False) -> int | None:
    """An fd holding an exclusive flock on `path`, or None when another process holds it.
    The path is never followed through a link (ELOOP, an OSError) and must be a regular file
    (OSError otherwise); `fresh`: it must not exist yet (O_EXCL)."""
    flags = os.O_RDWR | os.O_NONBLOCK | _NOFOLLOW | (os.O_CREAT if create else 0) | (
        os.O_EXCL if fresh else 0)
    fd = os.open(path, flags, _FILE_MODE)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file", str(path))
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except BaseException:
        os.close(fd)
        raise
    st = os.fstat(fd)
    _LOCK_FDS[fd] = (st.st_dev, st.st_ino)
    return fd


def drop_inherited_locks() -> None:
    """In a child forked from a command (the recording helper, a forked sweep worker): close
    its copies of the parent's lock fds. A flock belongs to the open file, which the fork
    shares, so a child holding a copy kept a run's stage or an output folder locked after
    its parent was killed, and the next run could not clean it up (a fresh-clone CI run met
    it). Closing the copies leaves the parent's locks held: a flock goes only with the last
    fd. An fd whose number now names another file (its lock was released and the number
    reused) is left alone."""
    for fd, ident in list(_LOCK_FDS.items()):
        try:
            st = os.fstat(fd)
        except OSError:
            continue
        if (st.st_dev, st.st_ino) == ident:
            with contextlib.suppress(OSError):
                os.close(fd)
    _LOCK_FDS.clear()


def _holder(path: Path) -> str:
    """The pid written in a held lock file (read without following a link or blocking on a
    FIFO), or '?'."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | _NOFOLLOW)
    except OSError:
        return "?"
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return "?"
        text = os.read(fd, 32).decode("ascii", "replace").strip()
    except OSError:
        return "?"
    finally:
        os.close(fd)
    return text if text.isdigit() else "?"


def _unlink_if_same(path: Path, fd: int) -> None:
    """Unlink `path` only when it is still the file open as `fd` (never what another put
    there)."""
    try:
        if os.path.samestat(os.fstat(fd), os.lstat(path)):
            os.unlink(path)
    except FileNotFoundError:
        pass


class DirLock:
    """An exclusive lock on an output folder (``DIR/.fwa-mj.lock``, fcntl.flock) for the
    whole time a command writes there; a second writer gets OutputError naming the holder."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> DirLock:
        for _ in range(100):
            try:
                fd = _try_flock(self.path, create=True)
            except OSError as exc:
                why = "it is a symbolic link" if exc.errno == errno.ELOOP else str(exc)
                raise OutputError(f"{self.path}: cannot use the lock file ({why}); fwa-mj "
                                  f"never writes through a link, remove it") from exc
            if fd is None:
                holder = _holder(self.path)
                raise OutputError(f"{self.folder}: another fwa-mj (pid {holder}) is writing "
                                  f"into this folder; wait for it to finish or choose another "
                                  f"--out")
            try:  # the holder unlinks the file on release: a lock on an unlinked file is none
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        else:  # pragma: no cover - the file replaced a hundred times in a row
            raise OutputError(f"{self.path}: the lock file keeps changing; try again")
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError as exc:  # a full disk: the lock holds without the pid in it
            if exc.errno != errno.ENOSPC:
                raise
        self._fd = fd
        return self

    def release(self) -> None:
        """Unlink the lock file (when it is still the one locked), then drop the lock (so
        nothing is left in the folder)."""
        if self._fd is not None:
            _unlink_if_same(self.path, self._fd)
            os.close(self._fd)  # closing the fd drops the flock
            self._fd = None

    def __enter__(self) -> DirLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


# ------------------------------------------------------------------------------ run folders


def _utc_stamp() -> str:
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())


def own_folder(path: Path) -> bool:
    """A real folder (not a link to one) of the user's: the only kind of stage fwa-mj makes,
    and so the only kind it removes or recovers."""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return stat.S_ISDIR(st.st_mode) and (not hasattr(os, "geteuid")
                                         or st.st_uid == os.geteuid())


def _remove(path: Path) -> None:
    """Remove a stage fwa-mj made (a folder of the user's); anything else is left alone."""
    if own_folder(path):
        shutil.rmtree(path, ignore_errors=True)


def _older_than(path: Path, seconds: float) -> bool:
    try:
        return time.time() - path.lstat().st_mtime > seconds
    except FileNotFoundError:
        return False


#: a run folder's stage as RunFolder names it: .stage-<label>-<UTC>-<token>
_RUN_STAGE_NAME = re.compile(rf"{re.escape(_RUN_STAGE)}[{SAFE_NAME_CHARS}]+-\d{{8}}T\d{{6}}Z-"
                             rf"[0-9a-f]{{6}}")


def clean_stale_stages(root: Path) -> list[Path]:
    """Remove the ``.stage-*`` folders under `root` whose owner is gone (its lock is free);
    returns them. A live run's stage is never touched: its owner holds the lock. Only what a
    RunFolder makes is removed: a real folder of the user's under a stage's name, and its
    regular lock file (a link or another user's entry there is left alone)."""
    removed: list[Path] = []
    try:
        entries = sorted(root.iterdir())
    except OSError:
        return removed
    for entry in entries:
        if not _RUN_STAGE_NAME.fullmatch(entry.name) or not own_folder(entry):
            continue
        lock = entry.with_name(entry.name + ".lock")
        if not _older_than(entry, _STALE_GRACE_S):
            continue
        fd = None
        if os.path.lexists(lock):
            try:
                fd = _try_flock(lock, create=False)
            except OSError:
                continue  # a link or something else planted as its lock: not ours to judge
            if fd is None:
                continue  # a run in progress
        try:
            _remove(entry)
            if fd is not None:
                _unlink_if_same(lock, fd)
        finally:
            if fd is not None:
                os.close(fd)
        removed.append(entry)
        _note(f"removed {entry}: the staging folder of a run that was killed before it "
              f"finished")
    for lock in root.glob(f"{_RUN_STAGE}*.lock"):  # a lock whose stage was renamed or removed
        if not _RUN_STAGE_NAME.fullmatch(lock.name[:-len(".lock")]) or \
                os.path.lexists(lock.with_name(lock.name[:-len(".lock")])) or \
                not _older_than(lock, _STALE_GRACE_S):
            continue
        try:
            fd = _try_flock(lock, create=False)
        except OSError:
            continue
        if fd is not None:
            _unlink_if_same(lock, fd)
            os.close(fd)
    return removed


def point_latest(root: Path, folder: Path) -> Path:
    """Make root/latest point at `folder`: a relative symlink replaced atomically, or, where
    symlinks cannot be made, a text file holding the folder's name."""
    link = root / LATEST
    if link.exists() and link.is_dir() and not link.is_symlink():
        _note(f"{link} is a real folder, not the pointer fwa-mj keeps; not updated")
        return link
    tmp = root / f".{LATEST}-{secrets.token_hex(4)}"
    try:
        os.symlink(folder.name, tmp)
        os.replace(tmp, link)
    except OSError:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        atomic_write_text(link, folder.name + "\n")
    return link


def latest_folder(root: Path) -> Path | None:
    """The folder runs/latest names (symlink or text file), or None."""
    link = Path(root) / LATEST
    if link.is_symlink():
        return (link.parent / os.readlink(link))
    if link.is_file():
        name = link.read_text(encoding="utf-8").strip()
        return link.parent / name if name and name_problem(name) is None else None
    return None


class RunFolder:
    """A new folder ``root/<label>-<UTC>-<token>/`` whose files appear at once.

    Files are written into :meth:`staged` paths (inside ``root/.stage-<...>/``, whose lock
    ``.stage-<...>.lock`` this process holds); :meth:`commit` renames the stage into place
    (a fresh token if the name is taken) and points ``root/latest`` at it; :meth:`discard`
    removes it. A stage left by a killed process is removed by the next RunFolder in `root`.
    """

    def __init__(self, root: Path, label: str):
        problem = name_problem(label, _MAX_LABEL_CHARS)
        if problem is not None:
            raise OutputError(f"{label!r}: cannot name a run folder: {problem}")
        self.root = check_output_dir(Path(root), create=True)
        self.label = label
        clean_stale_stages(self.root)
        self.name = self._fresh_name()
        stage = self.root / f"{_RUN_STAGE}{self.name}"
        self._lock_path = stage.with_name(stage.name + ".lock")
        try:
            fd = _try_flock(self._lock_path, create=True, fresh=True)
            if fd is None:  # pragma: no cover - a fresh random name someone else holds
                raise OutputError(f"{self._lock_path}: taken by another run; try again")
        except OSError as exc:
            raise write_error(self._lock_path, exc) from exc
        self._fd: int | None = fd
        try:
            stage.mkdir()
        except OSError as exc:
            self._unlock()
            raise write_error(stage, exc) from exc
        self.stage = stage
        self.folder: Path | None = None

    def _fresh_name(self) -> str:
        return f"{self.label}-{_utc_stamp()}-{secrets.token_hex(3)}"

    def staged(self, name: str) -> Path:
        return inside(self.stage, name)

    def target(self, name: str) -> Path:
        """Where `name` will be once committed (the folder name may change if taken)."""
        return inside(self.root / self.name, name) if self.folder is None else \
            inside(self.folder, name)

    def commit(self) -> Path:
        """Rename the stage into place; returns the run's folder."""
        with signals_held():
            for _ in range(100):
                final = self.root / self.name
                try:
                    if final.exists() or final.is_symlink():
                        raise FileExistsError(final)
                    os.rename(self.stage, final)
                    break
                except FileExistsError:
                    self.name = self._fresh_name()
                except OSError as exc:
                    self.discard()
                    raise write_error(final, exc) from exc
            else:  # pragma: no cover - a hundred random names taken
                raise OutputError(f"{self.root}: no free run-folder name")
            self.folder = final
            self._unlock()
            try:
                point_latest(self.root, final)
            except OSError as exc:
                _note(f"{self.root / LATEST}: not updated: {exc}")
        return final

    def discard(self) -> None:
        if self.folder is None:
            _remove(self.stage)
        self._unlock()

    def _unlock(self) -> None:
        if self._fd is not None:
            _unlink_if_same(self._lock_path, self._fd)
            os.close(self._fd)
            self._fd = None


# ------------------------------------------------------------------------------ --out sets


def _finish_commit(out: Path, stage: Path, names: Sequence[str],
                   written: Sequence[str]) -> None:
    """Move the old set aside (reverse order: metrics first), the new one in (metrics last),
    then delete the stage and the old set. `names`: the set's files; `written`: those the new
    set has. Idempotent, so it also finishes a commit a kill cut short. Only regular files of
    the user's are moved aside or replaced: anything else in a result's place (a folder, a
    link) stops the commit (OutputError) before a file moves."""
    for name in names:
        why = not_ours(out / name)
        if why is not None:
            raise OutputError(f"{out / name}: {why} where fwa-mj would write a result; it "
                              f"replaces only regular files of yours, so move it away")
    old = stage / ".old"
    old.mkdir(exist_ok=True)
    for name in reversed(names):
        dst = out / name
        not_yet_in = name in written and (stage / name).exists()
        if (not_yet_in or name not in written) and (dst.exists() or dst.is_symlink()):
            os.replace(dst, old / name)
    for name in names:
        if name in written and (stage / name).exists():
            os.replace(stage / name, out / name)
    _fsync_dir(out)
    shutil.rmtree(stage, ignore_errors=True)


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


#: a --out set's stage as tempfile.mkdtemp names it
_SET_STAGE_NAME = re.compile(rf"{re.escape(_SET_STAGE)}[A-Za-z0-9_]+")
_MARKER_BYTES = 1 << 20


def _read_small(path: Path, limit: int = _MARKER_BYTES) -> str:
    """The text of a small regular file, read without following a link or blocking on a FIFO
    (OSError otherwise, ValueError when it is larger than `limit`)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | _NOFOLLOW)
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "not a regular file", str(path))
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"{path}: larger than {limit} bytes")
    return data.decode("utf-8")


def recover_sets(out: Path) -> list[Path]:
    """Stages a killed fwa-mj left in `out` (the caller holds out's DirLock): a commit that
    had begun is finished (the new set replaces the old), any other stage is removed."""
    done: list[Path] = []
    for stage in sorted(Path(out).glob(f"{_SET_STAGE}*")):
        if not _SET_STAGE_NAME.fullmatch(stage.name) or not own_folder(stage):
            continue  # not a stage this user's fwa-mj made (a planted link, another's folder)
        try:
            plan = json.loads(_read_small(stage / _COMMITTING))
        except (OSError, ValueError):
            plan = None
        names = plan.get("names") if isinstance(plan, dict) else None
        written = plan.get("written") if isinstance(plan, dict) else None
        if isinstance(names, list) and isinstance(written, list) and all(
                isinstance(n, str) and name_problem(n) is None for n in names + written):
            _finish_commit(Path(out), stage, names, written)
            _note(f"{out}: finished writing the results whose commit a killed fwa-mj had "
                  f"begun ({', '.join(names)})")
        else:
            shutil.rmtree(stage, ignore_errors=True)
            _note(f"removed {stage}: the staging folder of a run that was killed before it "
                  f"finished")
        done.append(stage)
    return done


class FileSet:
    """A set of files written into `out` under their exact names, appearing at once.

    `names`: every file the set may hold, in the order they are moved in (the last, the
    metrics, seals the set); an existing file of that list is refused unless `force`, and is
    replaced (or removed, when this set does not write it) by the commit, so the folder never
    holds files of two runs under one stem. The caller holds out's DirLock.
    """

    def __init__(self, out: Path, names: Sequence[str], *, force: bool,
                 inputs: Iterable[Path] = ()):
        self.out = Path(out)
        self.names = list(names)
        for name in self.names:
            inside(self.out, name)
        recover_sets(self.out)
        check_targets([self.out / n for n in self.names], force, inputs)
        try:
            self.stage = Path(tempfile.mkdtemp(prefix=_SET_STAGE, dir=self.out))
        except OSError as exc:
            raise write_error(self.out, exc) from exc
        self.committed = False

    def staged(self, name: str) -> Path:
        if name not in self.names:
            raise ValueError(f"{name}: not one of this set's files {self.names}")
        return inside(self.stage, name)

    def target(self, name: str) -> Path:
        return inside(self.out, name)

    def commit(self) -> list[Path]:
        """Move the staged files into place (old ones of the set replaced); returns them."""
        written = [n for n in self.names if (self.stage / n).exists()]
        marker = self.stage / _COMMITTING
        with signals_held():
            try:
                atomic_write_text(marker, json.dumps({"names": self.names,
                                                      "written": written}))
            except OSError as exc:
                self.discard()
                raise write_error(self.out / self.names[-1], exc) from exc
            try:
                _finish_commit(self.out, self.stage, self.names, written)
            except OSError as exc:
                self._roll_back(written)
                raise write_error(self.out, exc) from exc
        self.committed = True
        return [self.out / n for n in written]

    def _roll_back(self, written: Sequence[str]) -> None:
        """After a failed commit in this process: the new files out, the old ones back."""
        old = self.stage / ".old"
        for name in written:
            if not (self.stage / name).exists() and (self.out / name).exists():
                with contextlib.suppress(OSError):
                    os.replace(self.out / name, self.stage / name)
        for name in self.names:
            if (old / name).exists():
                with contextlib.suppress(OSError):
                    os.replace(old / name, self.out / name)
        shutil.rmtree(self.stage, ignore_errors=True)

    def discard(self) -> None:
        if not self.committed:
            shutil.rmtree(self.stage, ignore_errors=True)
