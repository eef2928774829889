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


def run_files(sc: Scenario, out: Path, record: bool) -> RunFiles:
    stem = run_stem(sc.name, sc.plant.kind, sc.controller.kind)
    return RunFiles(out / f"{stem}.metrics.json", out / f"{stem}.manifest.json",
                    out / f"{stem}.rrd" if record else None)


def fly_and_write(sc: Scenario, out: Path, *, scenario_path: Path | None,
                  inputs: list[Path], force: bool, record: bool,
                  progress: Callable[[float, float], None] | None = None,
                  stop: Callable[[], bool] | None = None,
                  check_only: bool = False) -> tuple[RunResult, dict[str, Any], RunFiles]:
    """Fly `sc` and write its files into `out` (which the caller has checked).

    Existing results are refused unless `force`; an input file is never overwritten.
    Raises ConfigError for a controller that cannot be built (bad input).
    """
    files = run_files(sc, out, record)
    check_targets(files.all(), force, inputs)
    try:
        controller = make_controller(sc)
    except ValueError as exc:  # a custom controller that cannot be imported or built
        raise ConfigError(str(inputs[0]) if inputs else sc.name,
                          [Issue("controller", str(exc))]) from exc
    manifest = build_manifest(sc, scenario_path)
    res = simulate(sc, progress=progress, stop=stop, controller=controller)
    metrics = compute_metrics(res)
    atomic_write_json(files.manifest, manifest)
    if files.recording is not None:
        from fwa_mj.record import write_recording

        write_recording(res, metrics, files.recording)
    atomic_write_json(files.metrics, metrics)
    return res, metrics, files
