"""One run, end to end, as the CLI's `run` and `compare` both do it: check the outputs before
flying, fly, then write manifest, recording and metrics atomically.

Kept apart from the runner (`sim.simulate`, which writes nothing) so that every command that
produces run files produces exactly the same files with the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fwa_mj.config import Scenario
from fwa_mj.manifest import build_manifest
from fwa_mj.metrics import compute_metrics
from fwa_mj.outputs import atomic_write_json, check_targets, run_stem
from fwa_mj.schema import ConfigError, Issue
from fwa_mj.sim import RunResult, make_controller, simulate

__all__ = ["RunFiles", "run_files", "fly_and_write"]


@dataclass(frozen=True)
class RunFiles:
    metrics: Path
    manifest: Path
    recording: Path | None

    def all(self) -> list[Path]:
        return [p for p in (self.metrics, self.manifest, self.recording) if p is not None]


def run_files(sc: Scenario, out: Path, record: bool, stem: str | None = None) -> RunFiles:
    """The files of a run of `sc` in `out`; `stem` replaces <scenario>-<plant>-<controller>."""
    stem = stem or run_stem(sc.name, sc.plant.kind, sc.controller.kind)
    return RunFiles(out / f"{stem}.metrics.json", out / f"{stem}.manifest.json",
                    out / f"{stem}.rrd" if record else None)


def fly_and_write(sc: Scenario, out: Path, *, scenario_path: Path | None,
                  inputs: list[Path], force: bool, record: bool,
                  progress: Callable[[float, float], None] | None = None,
                  stop: Callable[[], bool] | None = None,
                  check_only: bool = False,
                  stem: str | None = None) -> tuple[RunResult, dict[str, Any], RunFiles]:
    """Fly `sc` and write its files into `out` (which the caller has checked).

    Existing results are refused unless `force`; an input file is never overwritten.
    Raises ConfigError for a controller that cannot be built (bad input). `stem`: file base
    name when it is not the default <scenario>-<plant>-<controller> (several seeds).
    """
    files = run_files(sc, out, record, stem)
    check_targets(files.all(), force, inputs)
    try:
        controller = make_controller(sc)
    except ValueError as exc:  # a custom controller that cannot be imported or built
        raise ConfigError(str(inputs[0]) if inputs else sc.name,
                          [Issue("controller", str(exc))]) from exc
    manifest = build_manifest(sc, scenario_path)
    if files.recording is not None:
        # imported before the flight: its cost (rerun, pyarrow) is paid up front, and a Ctrl-C
        # during a lazy import after the flight can no longer lose the run's files
        from fwa_mj.record import write_recording
    res = simulate(sc, progress=progress, stop=stop, controller=controller)
    metrics = compute_metrics(res)
    atomic_write_json(files.manifest, manifest)
    if files.recording is not None:
        write_recording(res, metrics, files.recording)
    atomic_write_json(files.metrics, metrics)
    return res, metrics, files
