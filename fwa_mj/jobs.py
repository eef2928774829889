"""One run, end to end, as the CLI's `run`, `compare` and `sweep --sample` do it: check the
outputs before flying, fly, then write manifest, recording and metrics into a staging folder
and commit them as one set (docs/design.md, "Outputs").

Kept apart from the runner (`sim.simulate`, which writes nothing) so that every command that
produces run files produces exactly the same files with the same numbers.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from fwa_mj.config import Scenario
from fwa_mj.histories_table import HISTORIES_SUFFIX
from fwa_mj.manifest import build_manifest
from fwa_mj.metrics import compute_metrics
from fwa_mj.outputs import FileSet, atomic_write_json, run_stem, write_error
from fwa_mj.schema import ConfigError, Issue
from fwa_mj.sim import ExitStatus, RunResult, make_controller, simulate

if TYPE_CHECKING:
    from fwa_mj.recording_helper import RecordingHelper

__all__ = ["RunFiles", "run_files", "set_names", "fly_and_write", "Destination", "InFolder",
           "out_set", "write_set"]


class Destination(Protocol):
    """Where a run's files go: written at staged(name), found at target(name) once
    committed (:class:`fwa_mj.outputs.RunFolder`, :class:`fwa_mj.outputs.FileSet`)."""

    def staged(self, name: str) -> Path: ...

    def target(self, name: str) -> Path: ...

    def commit(self) -> object: ...

    def discard(self) -> None: ...


class InFolder:
    """A run written into the stage of a folder that its owner commits as a whole (a
    compare without --out): commit and discard are the owner's."""

    def __init__(self, owner: Destination):
        self.owner = owner

    def staged(self, name: str) -> Path:
        return self.owner.staged(name)

    def target(self, name: str) -> Path:
        return self.owner.target(name)

    def commit(self) -> None:
        pass

    def discard(self) -> None:
        pass


@dataclass(frozen=True)
class RunFiles:
    metrics: Path
    manifest: Path
    recording: Path | None
    histories: Path | None = None

    def all(self) -> list[Path]:
        return [p for p in (self.metrics, self.manifest, self.recording, self.histories)
                if p is not None]


def set_names(stem: str, histories: bool = True) -> list[str]:
    """Every file of a run's set, in the order a commit moves them in (the metrics last: a
    metrics file present means the whole set is); `histories`: with the time histories'
    Parquet file (:mod:`fwa_mj.histories_table`)."""
    return [f"{stem}.rrd", *([f"{stem}.{HISTORIES_SUFFIX}"] if histories else []),
            f"{stem}.manifest.json", f"{stem}.metrics.json"]


def _stem(sc: Scenario, stem: str | None) -> str:
    return stem or run_stem(sc.name, sc.plant.kind, sc.controller.kind)


def run_files(sc: Scenario, out: Path, record: bool, stem: str | None = None,
              histories: bool = True) -> RunFiles:
    """The files of a run of `sc` in `out`; `stem` replaces <scenario>-<plant>-<controller>."""
    base = _stem(sc, stem)
    return RunFiles(out / f"{base}.metrics.json", out / f"{base}.manifest.json",
                    out / f"{base}.rrd" if record else None,
                    out / f"{base}.{HISTORIES_SUFFIX}" if histories else None)


def out_set(sc: Scenario, out: Path, *, force: bool, inputs: list[Path],
            stem: str | None = None, histories: bool = True) -> FileSet:
    """The staged set of a run of `sc` in an explicit --out folder (whose lock the caller
    holds); refused when results exist and not `force`."""
    return FileSet(out, set_names(_stem(sc, stem), histories), force=force, inputs=inputs)


def write_set(dest: Destination, writers: Sequence[tuple[str, Callable[[Path], object]]]) -> None:
    """Write each (name, writer) at its staged path, in order, then commit the set; any
    failure discards it. An OSError becomes OutputError naming the file's final path."""
    try:
        for name, write in writers:
            try:
                write(dest.staged(name))
            except OSError as exc:
                raise write_error(dest.target(name), exc) from exc
        dest.commit()
    except BaseException:
        dest.discard()
        raise


def fly_and_write(sc: Scenario, dest: Destination | Path, *, scenario_path: Path | None,
                  inputs: list[Path], record: bool,
                  progress: Callable[[float, float], None] | None = None,
                  stop: Callable[[], bool] | None = None,
                  stem: str | None = None,
                  force: bool = False,
                  helper: RecordingHelper | None = None,
                  histories: bool = True
                  ) -> tuple[RunResult, dict[str, Any], RunFiles]:
    """Fly `sc` and write its set into `dest`, committed once every file is complete.

    `dest` a folder: the set under its exact names there (:func:`out_set`, refused when it
    exists and not `force`; the caller holds the folder's lock if others may write there).

    Raises ConfigError for a controller that cannot be built (bad input), OutputError naming
    the file when a write fails (disk full, I/O), KeyboardInterrupt when stopped before the
    first control period; in each case `dest` is discarded, so nothing of this run is left.
    `stem`: file base name when it is not the default <scenario>-<plant>-<controller>.
    `helper`: a recording helper the caller forked earlier (`fwa-mj run` forks it before
    reading the scenario, so that its imports overlap the start-up too); taken over: it
    writes the recording (with `record`) and is ended here either way. None: one is forked
    here, right before the flight. `histories`: also write the time histories as
    ``<stem>.histories.parquet`` (:mod:`fwa_mj.histories_table`).
    """
    base = _stem(sc, stem)
    rrd, manifest_name, metrics_name = f"{base}.rrd", f"{base}.manifest.json", \
        f"{base}.metrics.json"
    histories_name = f"{base}.{HISTORIES_SUFFIX}" if histories else None
    if helper is not None and not record:
        helper.end()
        helper = None
    if isinstance(dest, Path):
        try:
            dest = out_set(sc, dest, force=force, inputs=inputs, stem=stem,
                           histories=histories)
        except BaseException:
            if helper is not None:
                helper.end()
            raise
    try:
        built_at = time.perf_counter()
        try:
            controller = make_controller(sc)
        except ValueError as exc:  # a custom controller that cannot be imported or built
            raise ConfigError(str(inputs[0]) if inputs else sc.name,
                              [Issue("controller", str(exc))]) from exc
        build_s = time.perf_counter() - built_at  # inside realtime_factor (README "Speed")
        manifest = build_manifest(sc, scenario_path)
        manifest["outputs"] = {"metrics": metrics_name, "recording": rrd if record else None,
                               "histories": histories_name}
        write_recording: Callable[[RunResult, dict[str, Any], Path], object] | None = None
        if record:
            # the recording stack (rerun, pyarrow: ~0.7 s) is imported by a forked helper
            # while this process flies (fwa_mj/recording_helper.py); where it cannot fork,
            # here and now: paid up front, and a Ctrl-C during a lazy import after the
            # flight can no longer lose the run's files
            if helper is None:
                from fwa_mj.recording_helper import start as start_helper

                helper = start_helper()
            if helper is not None:
                write_recording = helper.write
            else:
                from fwa_mj.record import write_recording
        res = simulate(sc, progress=progress, stop=stop, controller=controller)
        # built here, outside simulate(), so that a custom controller's failure is bad input:
        # its build still counts in realtime_factor, as simulate() building it would
        res = replace(res, wall_s=res.wall_s + build_s)
        if res.status is ExitStatus.INTERRUPTED and res.n == 0:
            raise KeyboardInterrupt  # a signal in start-up, before the first period: no set
        metrics = compute_metrics(res)
        writers: list[tuple[str, Callable[[Path], object]]] = [
            (manifest_name, lambda p: atomic_write_json(p, manifest))]
        if write_recording is not None:
            writers.append((rrd, lambda p: write_recording(res, metrics, p)))
        if histories_name is not None:
            from fwa_mj.histories_table import write_histories

            writers.append((histories_name, lambda p: write_histories(res, p)))
        writers.append((metrics_name, lambda p: atomic_write_json(p, metrics)))
        write_set(dest, writers)
    except BaseException:
        dest.discard()
        raise
    finally:
        if helper is not None:
            helper.end()
    files = RunFiles(dest.target(metrics_name), dest.target(manifest_name),
                     dest.target(rrd) if record else None,
                     dest.target(histories_name) if histories_name is not None else None)
    return res, metrics, files
