"""`fwa-mj export`: a run's time histories as Parquet, for a run written without them (an
older run, or `run --no-histories`), by flying its manifest again."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fwa_mj.cli.common import StopFlag, guard, security_options
from fwa_mj.commands import EXIT_BAD_INPUT, EXIT_OK, Subcommand

#: the stored metrics a re-flown run must reproduce to count as the same run
_SAME_RUN_KEYS = ("status", "t_end_s")


def _manifest_of(path: Path) -> tuple[Path, Path | None, str]:
    """(manifest, metrics or None, stem) of a run folder, metrics or manifest file."""
    from fwa_mj.report import MANIFEST_SUFFIX, METRICS_SUFFIX, ReportError, find_input

    kind, file = find_input(path)
    if kind != "run":
        raise ReportError(f"{path}: expected a run (its folder, .metrics.json or "
                          f".manifest.json), got a {kind} file")
    suffix = METRICS_SUFFIX if file.name.endswith(METRICS_SUFFIX) else MANIFEST_SUFFIX
    stem = file.name[: len(file.name) - len(suffix)]
    manifest, metrics = file.with_name(stem + MANIFEST_SUFFIX), file.with_name(stem
                                                                              + METRICS_SUFFIX)
    if not manifest.is_file():
        raise ReportError(f"{file}: its manifest {manifest.name} is not beside it (export "
                          f"flies the run again from it)")
    return manifest, (metrics if metrics.is_file() else None), stem


def run(args: argparse.Namespace) -> int:
    import json

    from fwa_mj.histories_table import HISTORIES_SUFFIX, write_histories
    from fwa_mj.manifest import scenario_from_manifest
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.outputs import check_targets
    from fwa_mj.report import ReportError
    from fwa_mj.sim import simulate

    try:
        manifest, metrics_path, stem = _manifest_of(Path(args.run))
    except ReportError as exc:
        print(f"fwa-mj: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    target = Path(args.out) if args.out else manifest.with_name(stem + HISTORIES_SUFFIX)
    check_targets([target], args.force, [manifest])
    # the checks `run --from-manifest` applies: version and hashes, code, memory
    sc = scenario_from_manifest(manifest, verify=not args.ignore_hashes)
    guard(args, [sc], str(manifest))
    stored = json.loads(metrics_path.read_text()) if metrics_path is not None else None
    with StopFlag() as stop:
        stop_at = None
        if stored is not None and stored.get("status") == "interrupted":
            periods = int(round(float(stored["t_end_s"]) / sc.control_period_s))
            calls = iter(range(10**12))
            stop_at = lambda: next(calls) >= periods or stop()  # noqa: E731
        res = simulate(sc, stop=stop_at or stop)
    if stored is not None:
        again = compute_metrics(res)
        for key in _SAME_RUN_KEYS:
            a, b = stored.get(key), again.get(key)
            if not (a == b or (isinstance(a, float) and isinstance(b, float)
                               and math.isclose(a, b, rel_tol=1e-9))):
                print(f"fwa-mj: note: re-flown {key} = {b} differs from the stored {a} (a "
                      f"run of another version of the code?); the file holds the re-flown "
                      f"run", file=sys.stderr)
    write_histories(res, target)
    if not args.quiet:
        print(f"wrote {target} ({res.n} rows)")
    return EXIT_OK


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", metavar="RUN", help="a run's folder, .metrics.json or .manifest.json")
    p.add_argument("--out", metavar="FILE", help="write here instead of "
                   "<stem>.histories.parquet beside the manifest")
    p.add_argument("--force", action="store_true", help="overwrite an existing file")
    p.add_argument("--ignore-hashes", action="store_true",
                   help="fly even when the manifest's version or the hashes of the files it "
                   "flew do not match")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    security_options(p)


COMMAND = Subcommand(
    name="export", help="write a run's time histories as Parquet (re-flies its manifest)",
    description="Write RUN's time histories, one column per signal (state, reference, command, "
    "actuators, estimator, the controller's telemetry), to <stem>.histories.parquet beside its "
    "manifest, for pandas, polars or any Arrow reader. The run is flown again from its "
    "manifest with the checks of `run --from-manifest` (version and file hashes, "
    "--allow-code, the memory limit): deterministic, so the same run bit for bit. `fwa-mj run` "
    "writes the file itself unless --no-histories. Exit codes: 0 written, 2 bad input.",
    add_arguments=add_arguments, run=run)
