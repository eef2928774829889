"""Flying a sweep: tasks, worker processes, Dask, the journal and --resume, one sample alone
and the throughput benchmark.

Workers run :func:`_run_task` of this module (process pools and Dask pickle it by module
path), so everything a task needs is importable from here.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import itertools
import json
import multiprocessing
import os
import re
import secrets
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from fwa_mj.config import Scenario
from fwa_mj.outputs import (
    DirLock,
    OutputError,
    RunFolder,
    atomic_write_json,
    atomic_write_text,
    check_output_dir,
    check_targets,
    drop_inherited_locks,
    inside,
    not_ours,
    own_folder,
    run_stem,
    write_error,
)
from fwa_mj.scenario import read_yaml
from fwa_mj.schema import ConfigError, Issue
from fwa_mj.security import check_memory
from fwa_mj.sweep.study import Study, load_sweep, sample_overrides, sample_scenario, sample_values
from fwa_mj.sweep.summary import STATUSES, csv_text, sample_row, summarize, summary_markdown

__all__ = ["run_sweep", "SweepOutcome", "fly_sample", "new_sweep_folder", "newest_sweep_folder",
           "benchmark_throughput", "ProgressBar",
           "sweep_paths", "default_workers", "SweepRunError", "SchedulerError",
           "JOURNAL_VERSION", "JournalDamaged"]

JOURNAL_VERSION = 2  # 2: every row carries its sha256
#: BLAS/OpenMP pools pinned to one thread in worker processes: one sample per core, no
#: oversubscription (the models' matrices are tiny; threads only cost).
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


# ------------------------------------------------------------------------------ workers


@dataclass(frozen=True)
class _Task:
    index: int
    scenario: Scenario


@dataclass(frozen=True)
class _Outcome:
    index: int
    status: str
    reason: str
    metrics: dict[str, Any] | None
    wall_s: float = 0.0  # of the flight, where it flew
    cpu_s: float = 0.0  # process CPU time of the flight (load-independent cost)


#: in pool workers, a byte of shared memory the parent sets to stop them; None elsewhere. Not a
#: multiprocessing Event: its is_set() takes a lock shared by all processes, and a worker the
#: pool terminates (it does so to every worker when one dies) while inside is_set() leaves
#: that lock held, so the parent's next set() waits forever (met with forked workers, which
#: fly while a crashed sample breaks the pool)
_STOP_EVENT: Any = None


def _stop_set() -> bool:
    return bool(_STOP_EVENT.value)


def _worker_init(stop_event: Any) -> None:
    """Pool worker start-up: Ctrl-C is the parent's business (it sets `stop_event`)."""
    global _STOP_EVENT
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker's copy of the parent's
    drop_inherited_locks()  # a forked worker's copies of the parent's output locks
    _STOP_EVENT = stop_event
    with contextlib.suppress(ImportError):
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)


def _run_task(task: _Task, stop: Callable[[], bool] | None = None) -> _Outcome:
    """Fly one sample (in a worker, a Dask task or in-process). Never raises."""
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.sim import simulate

    if stop is None and _STOP_EVENT is not None:
        stop = _stop_set
    t0, c0 = time.perf_counter(), time.process_time()
    status, reason, m = "error", "", None
    try:
        res = simulate(task.scenario, stop=stop)
        m = compute_metrics(res)
        status, reason = res.status.value, res.reason
    except ValueError as exc:  # a plant or controller refusing its parameters
        status, reason = "invalid", f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # a bug or an unusable plant: a row, never a crashed sweep
        status, reason = "error", f"{type(exc).__name__}: {exc}"
    return _Outcome(task.index, status, reason, m, time.perf_counter() - t0,
                    time.process_time() - c0)


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Child processes started inside see BLAS/OpenMP/numba pools of one thread."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class SweepRunError(OutputError):
    """The sweep cannot run in this environment (exit 2, like bad input)."""


class SchedulerError(SweepRunError):
    """The Dask scheduler cannot be used (missing dependency or unreachable)."""


def _dask_client(address: str) -> Any:
    try:
        from distributed import Client
    except ImportError as exc:
        raise SchedulerError("--scheduler needs Dask distributed, which is not installed: "
                             "pip install 'fwa-mj[dask]'") from exc
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise SchedulerError(f"cannot connect to the Dask scheduler at {address}: "
                             f"{type(exc).__name__}: {exc}") from exc


# ------------------------------------------------------------------------------ journal


def sweep_paths(name: str, out: Path) -> dict[str, Path]:
    return {"journal": inside(out, f"{name}.rows.jsonl"), "csv": inside(out, f"{name}.csv"),
            "summary_json": inside(out, f"{name}.summary.json"),
            "summary_md": inside(out, f"{name}.summary.md")}


#: a sweep's own folder under runs/ (no --out): <sweep>-sweep-<UTC>-<token>
_SWEEP_FOLDER = "{name}-sweep-"
#: UTC to the microsecond (two sweeps started in one second are still ordered), then a token
_STAMP = re.compile(r"(\d{8}T\d{6})(?:\.(\d{6}))?Z-[0-9a-f]{6}")


def new_sweep_folder(root: Path, name: str) -> Path:
    """A new, empty folder ``root/<sweep>-sweep-<UTC>-<token>/`` for a sweep without --out
    (docs/design.md, "Outputs"): the journal grows in it, so an interrupted sweep stays
    resumable there; runs/latest points at it once the sweep is complete."""
    root = check_output_dir(Path(root), create=True)
    for _ in range(100):
        now = time.time()
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime(now)) + f".{int(now % 1 * 1e6):06d}Z"
        folder = inside(root, f"{_SWEEP_FOLDER.format(name=name)}{stamp}-"
                              f"{secrets.token_hex(3)}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            continue
        except OSError as exc:
            raise write_error(folder, exc) from exc
    raise OutputError(f"{root}: no free sweep-folder name")  # pragma: no cover


def newest_sweep_folder(root: Path, name: str) -> Path | None:
    """The most recently started folder of sweep `name` under `root` (what --resume without
    --out continues), or None. Only a real folder of the user's counts: a link planted under
    a sweep folder's name would have the sweep write wherever it points."""
    prefix = _SWEEP_FOLDER.format(name=name)
    try:
        found = [p for p in Path(root).iterdir() if p.name.startswith(prefix)
                 and _STAMP.fullmatch(p.name[len(prefix):]) and own_folder(p)]
    except OSError:
        return None
    def started(p: Path) -> tuple[str, str]:
        m = _STAMP.fullmatch(p.name[len(prefix):])
        assert m is not None  # filtered above
        return m.group(1), m.group(2) or "000000"

    return max(found, key=started, default=None)


def _journal_header(study: Study) -> dict[str, Any]:
    return {"fwa_mj_sweep_journal": JOURNAL_VERSION, "sweep": study.name,
            "definition_sha256": study.definition_sha256, "samples": study.total}


def _row_checksum(row: Mapping[str, Any], wall_s: Any) -> str:
    """sha256 of a journal row's canonical JSON (with its wall time): a hand-edited or
    damaged row no longer matches it."""
    blob = json.dumps({"row": row, "wall_s": wall_s}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(blob.encode()).hexdigest()


class JournalDamaged(OutputError):
    """A journal with lines that are not rows it wrote (bad JSON, bad checksum, edited)."""


def _read_journal(study: Study, path: Path, *, repair: bool = False) -> tuple[
        dict[int, dict[str, Any]], list[str]]:
    """Rows already finished (by index) and the journal's intact lines.

    A last line without its newline is a write cut short by a kill: that sample flies again.
    Any other damaged line (bad JSON, a checksum that does not match, a sample index out of
    range or repeated) raises JournalDamaged naming the line numbers, unless `repair`: then
    the damaged rows are dropped and their samples fly again."""
    why = not_ours(path)
    if why is not None:
        raise OutputError(f"{path}: {why}, not the journal fwa-mj wrote; move it away, or use "
                          f"--force to start over")
    text = path.read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    try:
        header = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or "fwa_mj_sweep_journal" not in header:
        raise OutputError(f"{path}: not a fwa-mj sweep journal; use --force to start over")
    if header.get("fwa_mj_sweep_journal") != JOURNAL_VERSION:
        raise OutputError(f"{path}: a journal of version "
                          f"{header.get('fwa_mj_sweep_journal')!r}, this fwa-mj writes "
                          f"{JOURNAL_VERSION}; use --force to start over")
    if header.get("definition_sha256") != study.definition_sha256:
        raise OutputError(f"{path}: the journal belongs to another definition of this sweep "
                          f"(the sweep or its base scenario changed since it was started); "
                          f"use --force to start over")
    rows: dict[int, dict[str, Any]] = {}
    good = [lines[0]]
    damaged: list[str] = []
    cut_short = not text.endswith("\n")
    for number, line in enumerate(lines[1:], start=2):
        why = None
        try:
            entry = json.loads(line)
            row = entry["row"]
            index = int(row["sample"])
            if entry.get("sha256") != _row_checksum(row, entry.get("wall_s")):
                why = "checksum does not match (edited?)"
            elif not 0 <= index < study.total:
                why = f"sample {index} is not in this sweep of {study.total}"
            elif index in rows:
                why = f"sample {index} appears twice"
        except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError):
            if number == len(lines) and cut_short:
                continue  # a line cut short by a kill: that sample flies again
            why = "not a journal row (bad JSON or missing fields)"
        if why is not None:
            damaged.append(f"line {number}: {why}")
            continue
        rows[index] = entry
        good.append(line)
    if damaged and not repair:
        shown = "; ".join(damaged[:10]) + (f"; and {len(damaged) - 10} more"
                                            if len(damaged) > 10 else "")
        raise JournalDamaged(f"{path}: damaged journal: {shown}. Resume with --repair to drop "
                             f"those rows and fly their samples again, or --force to start "
                             f"over")
    return rows, good


class _Journal:
    def __init__(self, path: Path, lines: Sequence[str]):
        self.path = path
        try:
            atomic_write_text(path, "".join(line + "\n" for line in lines))
            # appended to through the file just written, never through a link put there since
            fd = os.open(path, os.O_WRONLY | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0))
            self._fh: TextIO = open(fd, "a", encoding="utf-8")  # noqa: SIM115 - long-lived
        except OSError as exc:
            raise write_error(path, exc) from exc

    def append(self, row: Mapping[str, Any], wall_s: float) -> None:
        entry = {"row": row, "wall_s": wall_s, "sha256": _row_checksum(row, wall_s)}
        try:
            self._fh.write(json.dumps(entry, allow_nan=False) + "\n")
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:  # a full disk: the rows so far stay, --resume goes on later
            raise write_error(self.path, exc) from exc

    def close(self) -> None:
        self._fh.close()


# ------------------------------------------------------------------------------ running


class ProgressBar:
    """done/total, failures and time left on stderr: redrawn in place on a terminal, one line
    per 10 % (or half-minute) otherwise, so logs stay readable."""

    def __init__(self, label: str, stream: TextIO | None = None, enabled: bool = True):
        self.label, self.enabled = label, enabled
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_step, self._last_t = -1, 0.0

    def __call__(self, done: int, total: int, failed: int, eta_s: float | None) -> None:
        if not self.enabled:
            return
        frac = done / total if total else 1.0
        width = 24
        bar = "#" * int(round(width * frac))
        left = "estimating" if eta_s is None else _duration(eta_s) + " left"
        text = (f"{self.label} [{bar:<{width}}] {done}/{total} ({100 * frac:.0f} %), "
                f"{failed} failed, {left}")
        if self.tty:
            self.stream.write("\r" + text + " " * 4)
        else:
            step, now = int(frac * 10), time.monotonic()
            if step == self._last_step and now - self._last_t < 30 and done < total:
                return
            self._last_step, self._last_t = step, now
            self.stream.write(text + "\n")
        self.stream.flush()

    def done(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _duration(s: float) -> str:
    s = max(0.0, s)
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{int(s // 60)} min {int(s % 60):02d} s"
    return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"


@dataclass(frozen=True)
class SweepOutcome:
    """What run_sweep did: every known row (sorted), whether it finished, files, timing."""

    study: Study
    rows: list[dict[str, Any]]
    complete: bool
    files: dict[str, Path]
    summary: dict[str, Any] | None
    timing: dict[str, Any]


def run_sweep(study: Study, out: Path, *, workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, force: bool = False,
              progress: Callable[[int, int, int, float | None], None] | None = None,
              stop: Callable[[], bool] | None = None,
              command: str | None = None, repair: bool = False,
              memory_limit_bytes: int | None = None) -> SweepOutcome:
    """Fly every sample of `study` not yet in the journal and write CSV and summary.

    workers: local processes (default: the CPUs; 1 flies in this process). scheduler: a Dask
    scheduler address (tcp://host:8786) to send the same tasks to instead. resume: continue
    the journal of an interrupted run; force: start over. Without either, existing results are
    refused (OutputError). stop() true ends the sweep early: finished rows stay in the journal,
    samples in flight are dropped (they fly again on --resume); the outcome is not complete.
    progress(done, total, failed, eta_s) after every row. command: how the summary's refly
    commands start (default ``fwa-mj sweep <sweep file>``). repair: with resume, drop the
    journal's damaged rows and fly those samples again (without it a damaged journal is
    refused, JournalDamaged, naming the lines). memory_limit_bytes: a sample whose histories
    would take more (fwa_mj.security.history_bytes) lands as invalid without flying.
    The returned timing dict holds wall_s, samples_flown, samples_per_minute, workers, backend.
    """
    if resume and force:
        raise OutputError("--resume and --force contradict each other: choose one")
    if repair and not resume:
        raise OutputError("--repair mends a journal on --resume: add --resume")
    with DirLock(out):  # one writer per folder: a second sweep or --resume is refused
        return _run_sweep(study, out, workers=workers, scheduler=scheduler, resume=resume,
                          force=force, progress=progress, stop=stop, command=command,
                          repair=repair, memory_limit_bytes=memory_limit_bytes)


def _run_sweep(study: Study, out: Path, *, workers: int | None, scheduler: str | None,
               resume: bool, force: bool,
               progress: Callable[[int, int, int, float | None], None] | None,
               stop: Callable[[], bool] | None, command: str | None, repair: bool,
               memory_limit_bytes: int | None) -> SweepOutcome:
    files = sweep_paths(study.name, out)
    # --resume may rewrite the CSV and summary; nothing ever overwrites an input file
    check_targets(files.values(), force or resume, [study.path, study.scenario_path])
    done_entries: dict[int, dict[str, Any]] = {}
    lines = [json.dumps(_journal_header(study))]
    if resume and files["journal"].exists():
        done_entries, lines = _read_journal(study, files["journal"], repair=repair)
    rows: dict[int, dict[str, Any]] = {i: e["row"] for i, e in done_entries.items()}
    resumed = len(rows)
    stop_fn: Callable[[], bool] = stop if stop is not None else (lambda: False)

    journal = _Journal(files["journal"], lines)
    t0 = time.perf_counter()
    flown = 0  # samples flown by this call (invalid ones land without flying)
    cpu_s = 0.0
    meta: dict[int, tuple[int, dict[str, Any]]] = {}

    def report() -> None:
        if progress is None:
            return
        remaining = study.total - len(rows)
        eta = (time.perf_counter() - t0) / flown * remaining if flown else None
        progress(len(rows), study.total, sum(not r["success"] for r in rows.values()), eta)

    def land(o: _Outcome, flew: bool = True) -> None:
        nonlocal flown, cpu_s
        seed, values = meta[o.index]
        row = sample_row(study, o.index, seed, values, o.status, o.reason, o.metrics)
        journal.append(row, o.wall_s)
        rows[o.index] = row
        flown += flew
        cpu_s += o.cpu_s
        report()

    def tasks() -> Iterator[_Task]:
        """Sample after sample (the workers start meanwhile); invalid ones land at once."""
        for i in range(study.total):
            if i in rows:
                continue
            seed, values, _ = sample_overrides(study, i)
            meta[i] = (seed, values)
            try:
                sc = sample_scenario(study, i)
                check_memory([sc], study.name, limit_bytes=memory_limit_bytes)
            except ConfigError as exc:
                land(_Outcome(i, "invalid", "; ".join(str(x) for x in exc.issues), None),
                     flew=False)
                continue
            yield _Task(i, sc)

    todo = study.total - len(rows)
    n_workers = min(workers or default_workers(), max(1, todo))
    backend = "in-process"
    try:
        report()
        if scheduler is not None:
            backend = f"dask {scheduler}"
            n_workers = _run_dask(scheduler, tasks(), land, stop_fn)
        elif n_workers <= 1:
            for task in tasks():
                if stop_fn():
                    break
                o = _run_task(task, stop_fn)
                if o.status == "interrupted":
                    break
                land(o)
        else:
            backend = "processes"
            _run_pool(n_workers, tasks(), land, stop_fn,
                      (study.base.plant.kind, study.base.controller.kind))
    finally:
        journal.close()
    wall = time.perf_counter() - t0
    timing = {"wall_s": wall, "samples_flown": flown,
              "samples_per_minute": 60.0 * flown / wall if wall > 0 and flown else None,
              "workers": n_workers, "backend": backend, "resumed_rows": resumed,
              "sample_cpu_s_mean": cpu_s / flown if flown else None}
    all_rows = [rows[i] for i in sorted(rows)]
    complete = len(rows) == study.total
    summary = None
    if complete:
        summary = summarize(study, all_rows, timing,
                            {k: str(v) for k, v in files.items()},
                            command or f"fwa-mj sweep {study.path}")
        writing = files["csv"]
        try:
            atomic_write_text(writing, csv_text(study, all_rows))
            writing = files["summary_json"]
            atomic_write_json(writing, summary)
            writing = files["summary_md"]
            atomic_write_text(writing, summary_markdown(summary))
        except OSError as exc:
            raise write_error(writing, exc) from exc
    return SweepOutcome(study, all_rows, complete, files, summary, timing)


_Land = Callable[[_Outcome], None]


def _warm_up(plant: str, controller: str) -> int:
    """First call in a new worker: import the flight modules (the study's plant and
    controller components warm themselves up) while the parent is still sampling, and prove
    the worker started."""
    import fwa_mj.metrics  # noqa: F401
    import fwa_mj.sim  # noqa: F401
    from fwa_mj.registry import CONTROLLERS, PLANTS

    for comp in (PLANTS.get(plant), CONTROLLERS.get(controller)):
        if comp.warm_up is not None:
            comp.warm_up()
    return os.getpid()


def _drive(executor: cf.Executor, tasks: Iterator[_Task], land: _Land,
           stop: Callable[[], bool], max_inflight: int | Callable[[], int],
           on_stop: Callable[[], None]) -> tuple[list[_Task], list[_Task]]:
    """Keep up to `max_inflight` tasks submitted (a callable: asked again as results land,
    for a cluster whose workers come and go) and land results as they come.

    Returns the tasks a broken process pool lost: (in flight when it broke, taken from
    `tasks` but not sent); `tasks` holds the rest. Outcomes 'interrupted' are dropped (those
    samples fly again on --resume).
    """
    pending: deque[_Task] = deque()
    source = iter(tasks)
    exhausted = False
    inflight: dict[cf.Future[_Outcome], _Task] = {}
    crashed: list[_Task] = []
    stopping = False
    while True:
        if not stopping and stop():
            stopping = True
            on_stop()
            for f in list(inflight):
                if f.cancel():
                    del inflight[f]
            pending.clear()
        try:
            limit = max_inflight() if callable(max_inflight) else max_inflight
            while len(inflight) < limit and not stopping:
                if not pending:
                    nxt = None if exhausted else next(source, None)
                    if nxt is None:
                        exhausted = True
                        break
                    pending.append(nxt)
                task = pending.popleft()
                inflight[executor.submit(_run_task, task)] = task
        except BrokenProcessPool:
            pending.appendleft(task)
            break
        if not inflight:
            break
        finished, _ = cf.wait(list(inflight), timeout=0.2, return_when=cf.FIRST_COMPLETED)
        for f in finished:
            task = inflight.pop(f)
            if f.cancelled():
                continue
            try:
                o = f.result()
            except BrokenProcessPool:
                crashed.append(task)
                continue
            except Exception as exc:  # the executor could not run it (e.g. a lost worker)
                if stopping:
                    continue
                o = _Outcome(task.index, "error", f"{type(exc).__name__}: {exc}", None)
            if o.status != "interrupted":
                land(o)
        if crashed:
            break
    if stopping:
        return [], []
    return crashed + list(inflight.values()), list(pending)


#: how pool workers start: None picks (:func:`_start_method`), "fork" or "spawn" forces one
START_METHOD: str | None = None


def _start_method() -> str:
    """"fork" from the warmed-up parent on Linux while it runs no other Python thread, else
    "spawn" (docs/design.md, "Outputs"; docs/scaling.md).

    A forked worker inherits the parent's imports (numpy, scipy, MuJoCo, numba, OSQP: about
    2 s per spawned worker) and flies its first sample at once. It is safe here because
    nothing forked holds a lock another thread could own: the parent has one Python thread
    (checked), has not imported rerun (checked: its native runtime's threads are invisible to
    Python; a sweep never imports it), MuJoCo, OSQP and numba (no parallel kernels) start no
    threads, and OpenBLAS re-initialises its pool in the child (pthread_atfork). Elsewhere
    (macOS, whose system libraries are not fork-safe; a parent with threads, such as a Dask
    client's) the workers are spawned as before."""
    if START_METHOD is not None:
        return START_METHOD
    if (sys.platform.startswith("linux") and threading.active_count() == 1
            and "rerun" not in sys.modules
            and "fork" in multiprocessing.get_all_start_methods()):
        return "fork"
    return "spawn"


def _run_pool(n_workers: int, tasks: Iterator[_Task], land: _Land,
              stop: Callable[[], bool], kinds: tuple[str, str]) -> None:
    """Worker processes, all started at once while the parent still samples: forked from
    this process once it has imported the flight modules (:func:`_start_method`), or spawned
    (safe beside threads, MuJoCo and numba).

    A worker that dies (a crash in native code) breaks the pool: it is rebuilt, the samples
    that were in flight are flown again one at a time, and the one that kills its worker a
    second time becomes an error row; the sweep goes on.
    """
    method = _start_method()
    if method == "fork":
        _warm_up(*kinds)  # imported once here, inherited by every worker
        sys.stdout.flush()  # a forked worker flushes its copy of these buffers when it ends
        sys.stderr.flush()
    ctx = multiprocessing.get_context(method)
    event = ctx.RawValue("b", 0)  # lock-free: see _STOP_EVENT

    def stop_workers() -> None:
        event.value = 1
    normal: Iterator[_Task] = iter(tasks)
    normal_done = False
    suspects: list[_Task] = []
    with _single_threaded_children():
        while suspects or not normal_done:
            isolate = bool(suspects)
            batch = iter(suspects) if isolate else normal
            size = 1 if isolate else n_workers
            pool = cf.ProcessPoolExecutor(max_workers=size, mp_context=ctx,
                                          initializer=_worker_init, initargs=(event,))
            try:
                pings = [pool.submit(_warm_up, *kinds) for _ in range(size)]
                crashed, unsent = _drive(pool, batch, land, stop,
                                         1 if isolate else 2 * size, stop_workers)
                if crashed and not any(f.done() and not f.cancelled() and f.exception() is None
                                       for f in pings):
                    raise SweepRunError(
                        "the worker processes die before flying any sample (their error is "
                        "printed above; usual causes: a main script without the "
                        "`if __name__ == \"__main__\":` guard that spawned processes need, or "
                        "code read from stdin); --workers 1 flies the sweep in this process")
            except BaseException:
                stop_workers()
                pool.shutdown(wait=False, cancel_futures=True)
                procs = getattr(pool, "_processes", None) or {}  # no public way before 3.14
                for proc in list(procs.values()):
                    proc.terminate()
                raise
            pool.shutdown(wait=True, cancel_futures=True)
            if stop():
                return
            if isolate:
                for task in crashed:  # alone in its worker, and it died again
                    land(_Outcome(task.index, "error", "the worker process died flying this "
                                  "sample, twice (a crash in native code?)", None))
                suspects = unsent + list(batch)
            else:
                normal_done = not crashed
                suspects = crashed
                normal = itertools.chain(unsent, normal)


#: how long a sweep waits for the first Dask worker (a batch queue may take a while)
DASK_WORKER_WAIT_S = 600.0


def _run_dask(address: str, tasks: Iterator[_Task], land: _Land,
              stop: Callable[[], bool]) -> int:
    """The tasks on a Dask cluster: two per worker thread in flight, counted again as results
    land, so workers that join later (dask-jobqueue jobs leaving the queue) get work too
    (docs/scaling.md). Returns the most worker threads seen."""
    client = _dask_client(address)
    try:
        try:
            client.wait_for_workers(1, timeout=DASK_WORKER_WAIT_S)
        except TimeoutError as exc:
            raise SchedulerError(f"no Dask worker joined the scheduler at {address} within "
                                 f"{DASK_WORKER_WAIT_S:g} s") from exc
        seen = [1]
        last = [0.0, 2]

        def inflight() -> int:  # the scheduler asked at most once a second
            now = time.monotonic()
            if now - last[0] >= 1.0:
                n = sum(client.nthreads().values())
                seen[0] = max(seen[0], n)
                last[:] = [now, 2 * max(1, n)]
            return int(last[1])

        executor = client.get_executor(pure=False)
        _drive(executor, tasks, land, stop, inflight, lambda: None)
        executor.shutdown(wait=False)
        return seen[0]
    finally:
        client.close()


# ------------------------------------------------------------------------------ one sample


def fly_sample(study: Study, index: int, out: Path | None, *, force: bool = False,
               record: bool = True, progress: Callable[[float, float], None] | None = None,
               stop: Callable[[], bool] | None = None,
               runs_root: Path = Path("runs")) -> tuple[Any, dict[str, Any], Any,
                                                        dict[str, Any]]:
    """Fly sample `index` alone as a normal run with its files (`fwa-mj sweep --sample K`):
    into a new run folder under `runs_root` when `out` is None, else into `out` (locked) under
    the run's exact names. Returns (RunResult, metrics, RunFiles, parameter values).
    ConfigError when its parameters make an invalid scenario."""
    from fwa_mj.jobs import fly_and_write, out_set

    if not 0 <= index < study.total:
        raise ConfigError(str(study.path), [Issue("", (
            f"--sample {index}: expected a sample index in 0..{study.total - 1}"))])
    _, values = sample_values(study, index)
    sc = sample_scenario(study, index)
    inputs = [study.path, study.scenario_path]
    if out is None:
        dest = RunFolder(runs_root, run_stem(sc.name, sc.plant.kind, sc.controller.kind))
        res, metrics, files = fly_and_write(sc, dest, scenario_path=study.scenario_path,
                                            inputs=inputs, record=record, progress=progress,
                                            stop=stop)
        return res, metrics, files, values
    out = check_output_dir(Path(out), create=False)
    with DirLock(out):
        res, metrics, files = fly_and_write(sc, out_set(sc, out, force=force, inputs=inputs),
                                            scenario_path=study.scenario_path, inputs=inputs,
                                            record=record, progress=progress, stop=stop)
    return res, metrics, files, values


# ------------------------------------------------------------------------------ benchmark


def benchmark_throughput(path: str | Path, *, samples: int, workers: int,
                         plant: str | None = None, duration_s: float | None = None,
                         seed: int = 0) -> dict[str, Any]:
    """Samples per minute of the first `samples` samples of a sweep (or of a scenario flown
    `samples` times) with `workers` local workers, in a throw-away folder.

    The wall time includes everything a user waits for: worker start-up (imports, numba cache
    loads), sampling, flying, journal, CSV and summary.
    """
    import tempfile

    p = Path(path)
    data = read_yaml(p)
    if "parameters" in data or "samples" in data:
        study = load_sweep(p, plant=plant, duration_s=duration_s)
    else:  # a scenario: the same one `samples` times (different derived seeds)
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "bench.yaml"
            f.write_text(json.dumps({"scenario": str(p.resolve()), "samples": samples,
                                     "seed": seed, "plant": plant, "duration_s": duration_s}))
            study = load_sweep(f)
    study = dataclasses.replace(study, total=min(samples, study.total))  # the first ones
    with tempfile.TemporaryDirectory() as tmp:
        outcome = run_sweep(study, Path(tmp), workers=workers)
    counts = {s: sum(r["status"] == s for r in outcome.rows) for s in STATUSES}
    return {**outcome.timing, "samples": len(outcome.rows), "statuses": counts,
            "sweep": study.name, "plant": study.base.plant.kind,
            "duration_s": study.base.duration_s}
