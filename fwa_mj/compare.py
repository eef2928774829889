"""`fwa-mj compare`: one scenario flown by every controller on every plant (and several seeds),
side by side.

Each combination is an ordinary run through :func:`fwa_mj.jobs.fly_and_write`, so it writes the
same metrics, manifest and recording files as `fwa-mj run` (with one seed, under exactly the same
names; with several, the stem gains ``-seed<k>``). The table's numbers are read from those runs'
metrics dicts, never recomputed, so they equal the single runs' numbers.

Table files, beside the runs' files: ``<scenario>.compare.json`` (every value, mean and std over
seeds) and ``<scenario>.compare.md`` (the same table for people). With several seeds a cell is
``mean ± std`` (sample standard deviation, ddof = 1) over the seeds whose value is not null; the
status column counts the seeds per exit status, so a mean over diverged runs never hides.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from fwa_mj.columns import METRICS, TERMINAL_WIDTH, Column
from fwa_mj.config import Scenario
from fwa_mj.jobs import Destination, InFolder, fly_and_write, out_set, run_files, write_set
from fwa_mj.outputs import (
    DirLock,
    FileSet,
    RunFolder,
    atomic_write_json,
    atomic_write_text,
    check_output_dir,
    check_targets,
    inside,
    run_stem,
)
from fwa_mj.registry import CONTROLLERS, PLANTS
from fwa_mj.scenario import OutputMismatch, load_scenario, unflown_defaults
from fwa_mj.schema import ConfigError, Issue
from fwa_mj.sim import ExitStatus

__all__ = ["COLUMNS", "CompareRun", "CompareResult", "plan_compare", "run_compare",
           "compare_table", "table_markdown", "COMPARE_VERSION"]

COMPARE_VERSION = 1

#: The table's columns (:mod:`fwa_mj.columns`): key, Markdown header, path into the metrics
#: dict and number format.
COLUMNS: tuple[Column, ...] = tuple(METRICS[name] for name in (
    "position_rmse_x_m", "position_rmse_y_m", "position_rmse_z_m", "position_rmse_norm_m",
    "position_max_error_m", "attitude_rmse_roll_rad", "attitude_rmse_pitch_rad",
    "attitude_rmse_yaw_rad", "force_rms_N", "torque_rms_Nm", "saturation_fraction",
    "mpc_median_solve_us", "actuator_saturation_max_fraction",
    "actuator_rate_limit_max_fraction", "residual_force_rms_N", "residual_moment_rms_Nm",
    "wing_power_left_W", "bank_mean_deg"))


class _Progress(Protocol):
    def __call__(self, t: float, total: float) -> None: ...

    def done(self) -> None: ...


@dataclass(frozen=True)
class CompareRun:
    """One combination to fly: its scenario (already validated) and its file stem."""

    plant: str
    controller: str
    seed: int
    scenario: Scenario
    stem: str
    #: the plant variant's overrides (e.g. {"plant.mujoco.actuation": "flapping"}); empty
    #: for a plant flown as configured
    variant: Mapping[str, Any] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class CompareResult:
    table: dict[str, Any]
    markdown: str
    files: list[Path]  # the table files written (empty when interrupted)
    run_files: list[Path]
    interrupted: bool
    any_diverged: bool
    folder: Path | None = None  # the compare's run folder (None with an explicit out)


def plan_compare(scenario_path: Path, controllers: Sequence[str], plants: Sequence[str],
                 seeds: int | None, *, variants: bool = False,
                 overrides: Mapping[str, Any] | None = None,
                 left_out: list[Issue] | None = None) -> list[CompareRun]:
    """Every (plant, controller, seed) scenario, validated before anything flies.

    A combination whose only problem is that the plant cannot take the controller's output
    (:class:`~fwa_mj.scenario.OutputMismatch`, e.g. the ornithopter autopilot's actuator
    commands on the reduced plant) is left out rather than refused, so that the default
    controllers and plants fly whatever can fly together; its issue, tagged with the
    combination, is appended to `left_out` (compare's table lists them). When every
    combination is left out, that is the ConfigError.

    seeds: None flies the scenario's own seed with `fwa-mj run`'s file names; N flies seeds
    0..N-1 with ``-seed<k>`` stems. variants: a plant that declares variants
    (:attr:`fwa_mj.registry.PlantComponent.variants`, e.g. the MuJoCo plant's actuation modes)
    is flown once per variant, labelled ``<plant>-<variant>`` in the table and the file stems.
    overrides: dotted keys set in every combination (the command line's --set) before its
    plant, controller and seed. All loader problems of all combinations are reported at once.
    """
    base_ov = dict(overrides or {})
    # the components this compare flies: a flat key of one of them (controller.entry of
    # custom) belongs to the file, and is set back to its default in the others' runs
    flown = {"plant": list(plants), "controller": list(controllers)}
    # the file's own problems once, not per combination
    load_scenario(scenario_path, base_ov, also_flown=flown)
    plan: list[CompareRun] = []
    problems: list[Issue] = []
    refused: list[Issue] = []
    source = str(scenario_path)
    seed_list: list[int | None] = list(range(seeds)) if seeds is not None else [None]
    for plant, label, plant_ov in _plant_variants(plants, variants):
        for controller in controllers:
            for seed in seed_list:
                ov: dict[str, Any] = {**base_ov, "plant.kind": plant, **plant_ov,
                                      "controller.kind": controller,
                                      **unflown_defaults({"plant": plant,
                                                          "controller": controller}, flown)}
                if seed is not None:
                    ov["seed"] = seed
                try:
                    sc = load_scenario(scenario_path, ov)
                except ConfigError as exc:
                    tag = f"(plant {label}, controller {controller}) "
                    mismatch = bool(exc.issues) and all(
                        isinstance(i, OutputMismatch) for i in exc.issues)
                    into = refused if mismatch else problems
                    for issue in exc.issues:
                        tagged = Issue(issue.path, tag + issue.message)
                        if tagged not in into:
                            into.append(tagged)
                    continue
                stem = run_stem(sc.name, label, controller)
                if seed is not None:
                    stem += f"-seed{seed}"
                plan.append(CompareRun(label, controller, sc.seed, sc, stem, plant_ov))
    if problems:
        raise ConfigError(source, problems)
    if not plan:  # nothing can fly: the mismatches are the error
        raise ConfigError(source, refused)
    if left_out is not None:
        left_out.extend(refused)
    return plan


def _plant_variants(plants: Sequence[str], variants: bool
                    ) -> list[tuple[str, str, Mapping[str, Any]]]:
    """(plant kind, label, overrides) per plant, or per declared variant of it."""
    out: list[tuple[str, str, Mapping[str, Any]]] = []
    for plant in plants:
        declared = PLANTS.get(plant).variants if variants else {}
        if not declared:
            out.append((plant, plant, {}))
        out += [(plant, f"{plant}-{name}", ov) for name, ov in declared.items()]
    return out


def table_paths(name: str, out: Path) -> tuple[Path, Path]:
    return inside(out, f"{name}.compare.json"), inside(out, f"{name}.compare.md")


def check_plants(plan: Sequence[CompareRun], source: str) -> None:
    """Build each plant kind once before flying, so a plant that is not usable (e.g. the MuJoCo
    plant missing a dependency or unfinished) is one clear error up front, not a crash after
    the other runs have flown."""
    from fwa_mj.disturbances import Disturbance
    from fwa_mj.sim import make_plant

    seen: set[str] = set()
    for run in plan:
        if run.plant in seen:
            continue
        seen.add(run.plant)
        try:
            make_plant(run.scenario, Disturbance(run.scenario.disturbance))
        except Exception as exc:  # any failure to build it means: this plant cannot fly now
            raise ConfigError(source, [Issue("plant.kind", (
                f"the {run.plant} plant cannot be built ({type(exc).__name__}: {exc}); "
                f"compare without it, e.g. --plants "
                f"{','.join(p for p in PLANTS.names() if p != run.plant)}"))]) from exc


def _get(m: dict[str, Any] | None, col: Column) -> float | None:
    value = col.get(m)
    return None if value is None else float(value)


def _stats(values: list[float | None]) -> dict[str, Any]:
    xs = [v for v in values if v is not None]
    if not xs:
        return {"mean": None, "std": None, "n": 0, "values": values}
    if all(x == xs[0] for x in xs):  # exactly the runs' number, no rounding through a sum
        return {"mean": xs[0], "std": 0.0 if len(xs) > 1 else None, "n": len(xs),
                "values": values}
    mean = math.fsum(xs) / len(xs)
    std = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (len(xs) - 1))
    return {"mean": mean, "std": std, "n": len(xs), "values": values}


def compare_table(scenario_path: Path, plan: Sequence[CompareRun],
                  metrics: Sequence[dict[str, Any]], files: Sequence[Path],
                  several_seeds: bool, left_out: Sequence[Issue] = ()) -> dict[str, Any]:
    """The JSON table: one row per (plant, controller), columns of :data:`COLUMNS`;
    ``left_out`` lists the combinations :func:`plan_compare` left out, and why."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i, run in enumerate(plan[:len(metrics)]):
        groups.setdefault((run.plant, run.controller), []).append(i)
    rows = []
    for (plant, controller), idx in groups.items():
        statuses: dict[str, int] = {}
        for i in idx:
            statuses[metrics[i]["status"]] = statuses.get(metrics[i]["status"], 0) + 1
        rows.append({
            "plant": plant, "controller": controller,
            "status": ", ".join(f"{n} {s}" for s, n in statuses.items()) if several_seeds
            else metrics[idx[0]]["status"],
            "statuses": statuses,
            "runs": [{"seed": plan[i].seed, "status": metrics[i]["status"],
                      "reason": metrics[i]["reason"], "metrics_file": str(files[i])}
                     for i in idx],
            "values": {col.name: _stats([_get(metrics[i], col) for i in idx])
                       for col in COLUMNS},
        })
    sc = plan[0].scenario
    return {
        "compare_version": COMPARE_VERSION,
        "scenario": sc.name,
        "scenario_file": str(scenario_path),
        "seeds": sorted({r.seed for r in plan}),
        "evaluation_start_s": sc.evaluation_start_s,
        "duration_s": sc.duration_s,
        "aggregation": "mean and sample std (ddof=1) over seeds with a non-null value"
        if several_seeds else "single run per combination",
        "columns": {col.name: ".".join(col.path) for col in COLUMNS},
        # the plant variants flown (--variants): each label's overrides, e.g. the actuation axis
        "variants": {r.plant: dict(r.variant) for r in plan if r.variant},
        "rows": rows,
        "left_out": [issue.message for issue in left_out],
    }


def _cell(stats: dict[str, Any], col: Column) -> str:
    text = col.format(stats["mean"], unit=False)
    if stats["mean"] is not None and stats["std"] is not None:
        text += f" ± {col.format(stats['std'], unit=False, digits=2)}"
    return text


def table_markdown(table: dict[str, Any], width: int = TERMINAL_WIDTH) -> str:
    """The table as GitHub Markdown (each column's significant digits; a std to 2).

    The metric columns are split over as many tables as it takes for every line to fit in
    `width` characters, each repeating plant and controller; divergence reasons follow as a
    list rather than as a table cell."""
    keys = ["plant", "controller"]
    rows = table["rows"]
    key_cells = [[row["plant"], row["controller"]] for row in rows]
    metric = [(col.header, [_cell(row["values"][col.name], col) for row in rows])
              for col in COLUMNS]
    metric.append(("status", [row["status"] for row in rows]))

    def line_width(cols: list[tuple[str, list[str]]]) -> int:
        widths = [max([len(h)] + [len(c) for c in cells]) for h, cells in cols]
        key_w = [max([len(k)] + [len(r[i]) for r in key_cells]) for i, k in enumerate(keys)]
        return sum(w + 3 for w in key_w + widths) + 1

    groups: list[list[tuple[str, list[str]]]] = [[]]
    for col in metric:
        if groups[-1] and line_width(groups[-1] + [col]) > width:
            groups.append([])
        groups[-1].append(col)
    lines = [f"### {table['scenario']}: compare "
             f"(seeds {', '.join(str(s) for s in table['seeds'])}; metrics over "
             f"t >= {table['evaluation_start_s']:g} s of {table['duration_s']:g} s)"]
    for group in groups:
        heads = keys + [h for h, _ in group]
        lines += ["", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        for i, kc in enumerate(key_cells):
            lines.append("| " + " | ".join(kc + [cells[i] for _, cells in group]) + " |")
    variants = table.get("variants") or {}
    if variants:  # say what each plant label flies (the actuation axis of the MuJoCo plant)
        lines += ["", "Plant variants (--variants):", *(
            f"- `{label}`: " + ", ".join(f"`{k}: {v}`" for k, v in ov.items())
            for label, ov in variants.items())]
    notes = [f"- {row['plant']}, {row['controller']}: {'; '.join(reasons)}"
             for row in rows
             if (reasons := sorted({r["reason"] for r in row["runs"] if r["reason"]}))]
    if notes:
        lines += ["", "Why runs did not complete:", *notes]
    if table.get("left_out"):
        lines += ["", "Left out (the plant cannot take the controller's output):",
                  *(textwrap.fill(message, width, initial_indent="- ", subsequent_indent="  ",
                                  break_long_words=False, break_on_hyphens=False)
                    for message in table["left_out"])]
    return "\n".join(lines) + "\n"


def default_controllers() -> list[str]:
    """The registered controllers compare flies when none are named."""
    return [c.name for c in CONTROLLERS if c.compare_by_default]


def default_plants() -> list[str]:
    """The registered plants compare flies when none are named."""
    return list(PLANTS.names())


def run_compare(scenario_path: Path, out: Path | None, *,
                controllers: Sequence[str] | None = None,
                plants: Sequence[str] | None = None, seeds: int | None = None,
                variants: bool = False, force: bool = False, record: bool = True,
                overrides: Mapping[str, Any] | None = None, runs_root: Path = Path("runs"),
                progress: Callable[[str], _Progress] | None = None,
                stop: Callable[[], bool] | None = None) -> CompareResult:
    """Fly every combination and write the table (docs/design.md, "Outputs").

    out None: everything goes into one new folder ``runs_root/<scenario>-compare-<UTC>-<token>/``
    that appears whole when the compare ends. out a folder (which must exist): each run's set
    and the table under their exact names there, each set appearing at once, with out locked
    against a second writer. Raises ConfigError (bad scenario, unusable plant) or OutputError
    (output folder unusable or locked, results exist and not `force`) before anything flies.
    Interrupted (stop() true): the finished runs' files are kept, the table is returned but not
    written; a KeyboardInterrupt keeps only what was committed before it (with out None:
    nothing).
    """
    scenario_path = Path(scenario_path)
    left_out: list[Issue] = []
    plan = plan_compare(scenario_path,
                        default_controllers() if controllers is None else controllers,
                        default_plants() if plants is None else plants, seeds,
                        variants=variants, overrides=overrides, left_out=left_out)
    name = plan[0].scenario.name
    if out is None:
        check_plants(plan, str(scenario_path))
        folder = RunFolder(runs_root, f"{name}-compare")
        try:
            result = _fly_plan(scenario_path, plan, folder, None, force=force, record=record,
                               several_seeds=seeds is not None, left_out=left_out,
                         progress=progress, stop=stop)
            folder.commit()
        except BaseException:
            folder.discard()
            raise
        return dataclasses.replace(result, folder=folder.folder)
    out = check_output_dir(Path(out), create=False)
    with DirLock(out):
        json_path, md_path = table_paths(name, out)
        targets = [json_path, md_path]
        for run in plan:
            targets += run_files(run.scenario, out, True, run.stem).all()
        check_targets(targets, force, [scenario_path])  # a set's every file, .rrd included
        check_plants(plan, str(scenario_path))
        return _fly_plan(scenario_path, plan, None, out, force=force, record=record,
                         several_seeds=seeds is not None, left_out=left_out,
                         progress=progress, stop=stop)


def _fly_plan(scenario_path: Path, plan: Sequence[CompareRun], folder: RunFolder | None,
              out: Path | None, *, force: bool, record: bool, several_seeds: bool,
              left_out: Sequence[Issue], progress: Callable[[str], _Progress] | None,
              stop: Callable[[], bool] | None) -> CompareResult:
    """Fly the plan into the stage of `folder`, or set by set into `out`."""
    name = plan[0].scenario.name
    metrics: list[dict[str, Any]] = []
    metric_files: list[Path] = []
    written: list[Path] = []
    interrupted = False
    for run in plan:
        label = f"{name} ({run.plant}, {run.controller}, seed {run.seed})"
        bar = progress(label) if progress is not None else None
        dest: Destination = (InFolder(folder) if folder is not None else
                             out_set(run.scenario, out or Path("."), force=force,
                                     inputs=[scenario_path], stem=run.stem))
        try:
            res, m, files = fly_and_write(
                run.scenario, dest, scenario_path=scenario_path, inputs=[scenario_path],
                record=record, progress=bar, stop=stop, stem=run.stem)
        finally:
            if bar is not None:
                bar.done()
        metrics.append(m)
        metric_files.append(files.metrics)
        written += files.all()
        if res.status is ExitStatus.INTERRUPTED:
            interrupted = True
            break
    table = compare_table(scenario_path, plan, metrics, metric_files, several_seeds, left_out)
    md = table_markdown(table)
    table_files: list[Path] = []
    if not interrupted:
        json_name, md_name = f"{name}.compare.json", f"{name}.compare.md"
        tables: Destination = (InFolder(folder) if folder is not None else
                               FileSet(out or Path("."), [md_name, json_name], force=True))
        write_set(tables, [(md_name, lambda p: atomic_write_text(p, md)),
                           (json_name, lambda p: atomic_write_json(p, table))])
        table_files = [tables.target(json_name), tables.target(md_name)]
    any_diverged = any(m["status"] != ExitStatus.COMPLETED.value for m in metrics)
    return CompareResult(table, md, table_files, written, interrupted, any_diverged)
