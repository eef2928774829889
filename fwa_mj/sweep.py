"""`fwa-mj sweep`: Monte-Carlo and grid studies over a base scenario.

A sweep file (YAML, read by the same strict reader and schema builder as scenarios)::

    name: paper_spiral_robustness          # output file names (default: the file's stem)
    description: "..."
    scenario: ../paper_spiral_disturbed.yaml   # base scenario, relative to this file
    plant: reduced                         # optional: plant.kind of every sample
    controller: ladrc_mpc                  # optional: controller.kind of every sample
    duration_s: 10.0                       # optional: shorten every sample
    overrides: {divergence.max_position_error_m: 2.0}   # optional fixed dotted-key overrides
    samples: 200                           # draws (per grid cell when there is a grid)
    seed: 2024
    success_rmse_m: null                   # optional: a completed sample above it fails too
    worst: 5                               # worst cases listed per kind in the summary
    parameters:
      - {kind: uniform, key: plant.mass_scale, low: 0.8, high: 1.2}
      - {kind: normal, key: noise.position_sigma_m, mean: 0.0, std: 0.02, clip_low: 0.0}
      - {kind: uniform, key: "disturbance.force[0].amplitude", apply: scale, low: 0, high: 3}
      - {kind: grid, key: controller.kind, values: [ladrc_mpc, pid]}

Parameter keys are dotted scenario keys with list indices (``disturbance.force[0].amplitude``,
``plant.inertia_scale[2]``; quote them inside YAML's {...} flow style, where [ is special),
checked against the resolved base scenario (every default is written out there, so an index
reaches any vector element or any listed term; a wrong key gets the nearest valid one).
``apply: set`` (default) writes the drawn value (a number given to a vector key is broadcast to
every element); ``apply: scale`` multiplies the base value by it (each element of a vector). Grid
parameters span a cartesian product (the last one varies fastest); ``samples`` draws are made
in each cell, so a sweep has ``samples * prod(len(values))`` samples.

Determinism: sample i's numbers come from ``np.random.SeedSequence(seed).spawn(...)[i]``
(built directly as ``SeedSequence(seed, spawn_key=(i,))``), split into one child for the
parameter draws (one draw per random parameter, in file order) and one for the run's seed.
Nothing depends on the global RNG, the order in which samples finish or the number of workers:
the CSV is byte-identical whatever runs it.

Files in the output folder, for a sweep named S:
  S.rows.jsonl     journal: a header line, then one finished row per line, flushed as it lands
                   (an interrupted sweep resumes from it with --resume)
  S.csv            one row per sample, sorted by index, no wall-clock columns
  S.summary.json   success rate, RMSE percentiles, worst cases with the command that reflies
                   each, failure dependence per parameter, timing
  S.summary.md     the same for people
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import dataclasses
import difflib
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from fwa_mj.config import ControllerConfig, PlantConfig, Scenario
from fwa_mj.outputs import OutputError, atomic_write_json, atomic_write_text, check_targets
from fwa_mj.scenario import (
    find_scenario,
    get_dotted,
    read_yaml,
    scenario_from_dict,
    scenario_to_dict,
    split_dotted,
)
from fwa_mj.schema import (
    ConfigError,
    Issue,
    _as_number,
    _typename,
    build,
    choice,
    integer,
    mapping,
    num,
    tagged_list,
    text,
)

__all__ = ["SweepConfig", "UniformParam", "NormalParam", "GridParam", "Study", "load_sweep",
           "sample_values", "sample_scenario", "run_sweep", "SweepOutcome", "fly_sample",
           "benchmark_throughput", "ProgressBar", "sweep_paths", "failure_dependence",
           "SUMMARY_VERSION", "STATUSES", "SweepRunError", "SchedulerError"]

SUMMARY_VERSION = 1
JOURNAL_VERSION = 1
STATUSES = ("completed", "diverged", "invalid", "error")
MAX_SAMPLES = 1_000_000
#: BLAS/OpenMP pools pinned to one thread in worker processes: one sample per core, no
#: oversubscription (the models' matrices are tiny; threads only cost).
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


# --------------------------------------------------------------------------- the file format


def _check_required(obj: Any, names: Sequence[str]) -> list[tuple[str, str]]:
    return [(n, "expected a value, got nothing") for n in names if getattr(obj, n) is None]


_APPLY_DOC = ("set: the drawn value replaces the base value; scale: it multiplies the base "
              "value (every element of a vector)")


@dataclass(frozen=True)
class UniformParam:
    """Uniform draw on [low, high)."""

    key: str | None = text(None, "dotted scenario key, e.g. plant.mass_scale or "
                           "disturbance.force[0].amplitude", nullable=True)
    low: float | None = num(None, "lower bound", nullable=True)
    high: float | None = num(None, "upper bound (>= low)", nullable=True)
    apply: str = choice("set", _APPLY_DOC, ("set", "scale"))
    name: str | None = text(None, "CSV column name (default: the key, or key:scale)",
                            nullable=True)

    def check(self) -> list[tuple[str, str]]:
        out = _check_required(self, ("key", "low", "high"))
        if self.low is not None and self.high is not None and self.high < self.low:
            out.append(("high", f"expected a value >= low = {self.low:g}, got {self.high:g}"))
        return out


@dataclass(frozen=True)
class NormalParam:
    """Gaussian draw, optionally clipped to [clip_low, clip_high]."""

    key: str | None = text(None, "dotted scenario key", nullable=True)
    mean: float | None = num(None, "mean", nullable=True)
    std: float | None = num(None, "standard deviation", lo=0, nullable=True)
    clip_low: float | None = num(None, "draws below are raised to this (null: no bound)",
                                 nullable=True)
    clip_high: float | None = num(None, "draws above are lowered to this (null: no bound)",
                                  nullable=True)
    apply: str = choice("set", _APPLY_DOC, ("set", "scale"))
    name: str | None = text(None, "CSV column name (default: the key, or key:scale)",
                            nullable=True)

    def check(self) -> list[tuple[str, str]]:
        out = _check_required(self, ("key", "mean", "std"))
        if (self.clip_low is not None and self.clip_high is not None
                and self.clip_high < self.clip_low):
            out.append(("clip_high", f"expected a value >= clip_low = {self.clip_low:g}, got "
                                     f"{self.clip_high:g}"))
        return out


@dataclass(frozen=True)
class GridParam:
    """Every value in turn (a grid axis; several grid parameters span their product)."""

    key: str | None = text(None, "dotted scenario key", nullable=True)
    apply: str = choice("set", _APPLY_DOC, ("set", "scale"))
    name: str | None = text(None, "CSV column name (default: the key, or key:scale)",
                            nullable=True)
    # `values` (a list of numbers, strings, booleans, nulls or number lists) is read by
    # load_sweep itself: the schema has no "list of anything" kind.
    values: tuple[Any, ...] = field(default=())

    def check(self) -> list[tuple[str, str]]:
        return _check_required(self, ("key",))


PARAMETER_KINDS = {"uniform": UniformParam, "normal": NormalParam, "grid": GridParam}


def _options(cls: Any, name: str) -> tuple[str, ...]:
    spec = {f.name: f for f in dataclasses.fields(cls)}[name].metadata["spec"]
    return tuple(spec.options)


@dataclass(frozen=True)
class SweepConfig:
    """A sweep file."""

    name: str | None = text(None, "name used in output file names (default: the file's stem)",
                            nullable=True)
    description: str = text("-", "one line saying what the study asks")
    scenario: str | None = text(None, "base scenario file, relative to the sweep file (or a "
                                "shipped scenario's name)", nullable=True)
    plant: str | None = text(None, "plant.kind of every sample (default: the scenario's)",
                             nullable=True)
    controller: str | None = text(None, "controller.kind of every sample (default: the "
                                  "scenario's)", nullable=True)
    duration_s: float | None = num(None, "duration_s of every sample (default: the "
                                   "scenario's)", "s", lo=0, lo_open=True, nullable=True)
    overrides: dict[str, object] = mapping("fixed dotted-key overrides of the base scenario, "
                                           "applied before any parameter")
    samples: int = integer(1, "Monte-Carlo draws (in each grid cell when there is a grid)",
                           lo=1, hi=MAX_SAMPLES)
    seed: int = integer(0, "root of every sample's SeedSequence", lo=0, hi=2**63 - 1)
    success_rmse_m: float | None = num(None, "a completed sample whose position RMSE norm "
                                       "exceeds this also counts as a failure (null: only "
                                       "completion counts)", "m", lo=0, lo_open=True,
                                       nullable=True)
    worst: int = integer(5, "worst failures and worst completed samples listed in the summary",
                         lo=0, hi=1000)
    parameters: tuple[object, ...] = tagged_list("the parameters to vary", PARAMETER_KINDS)

    def check(self) -> list[tuple[str, str]]:
        out = _check_required(self, ("scenario",))
        for attr, cls in (("plant", PlantConfig), ("controller", ControllerConfig)):
            value, options = getattr(self, attr), _options(cls, "kind")
            if value is not None and value not in options:
                hint = difflib.get_close_matches(value, options, n=1)
                out.append((attr, f"expected one of {', '.join(options)}, got the string "
                                  f"{value!r}" + (f" (did you mean '{hint[0]}'?)" if hint
                                                  else "")))
        return out


# ------------------------------------------------------------------------------ the study


@dataclass(frozen=True)
class Parameter:
    """One resolved parameter: its column name, key, distribution and the base value."""

    name: str
    key: str
    kind: str
    apply: str
    spec: Any  # UniformParam | NormalParam | GridParam
    base: Any

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "key": self.key, "kind": self.kind,
                             "apply": self.apply}
        s = self.spec
        if isinstance(s, UniformParam):
            d.update(low=s.low, high=s.high)
        elif isinstance(s, NormalParam):
            d.update(mean=s.mean, std=s.std, clip_low=s.clip_low, clip_high=s.clip_high)
        else:
            d["values"] = list(s.values)
        if self.apply == "scale":
            d["base"] = self.base
        return d


@dataclass(frozen=True)
class Study:
    """A validated sweep: the base scenario (with the sweep's fixed overrides) and parameters."""

    path: Path
    name: str
    config: SweepConfig
    scenario_path: Path
    base: Scenario
    base_dict: dict[str, Any]
    params: tuple[Parameter, ...]
    grid_sizes: tuple[int, ...]
    total: int
    definition_sha256: str


def _grid_values(raw: Any, path: str, issues: list[Issue]) -> tuple[Any, ...] | None:
    if not isinstance(raw, list) or not raw:
        issues.append(Issue(path, f"expected a non-empty list of values, got "
                                  f"{'nothing' if raw is None else _typename(raw)}"))
        return None
    out: list[Any] = []
    for i, v in enumerate(raw):
        where = f"{path}[{i}]"
        if isinstance(v, str) and _as_number(v) is not None:
            v = _as_number(v)  # YAML 1.1 reads 1e-3 (no dot) as a string
        if v is None or isinstance(v, bool) or (isinstance(v, str) and v.strip()):
            out.append(v)
        elif isinstance(v, (int, float)):
            if not math.isfinite(v):
                issues.append(Issue(where, f"expected a finite number, got {_typename(v)}"))
            out.append(v)
        elif isinstance(v, list) and v and all(
                _as_number(x) is not None and math.isfinite(float(x)) for x in v):
            out.append(tuple(v))
        else:
            issues.append(Issue(where, f"expected a number, a string, true/false, null or a "
                                       f"list of finite numbers, got {_typename(v)}"))
    return tuple(out)


def _leaf_paths(node: Any, prefix: str = "") -> Iterator[str]:
    if prefix:
        yield prefix
    if isinstance(node, Mapping):
        for k, v in node.items():
            yield from _leaf_paths(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(node, (list, tuple)):
        for i, v in enumerate(node):
            yield from _leaf_paths(v, f"{prefix}[{i}]")


def _suggest_key(key: str, paths: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, paths, n=1, cutoff=0.6)
    if not close:
        last = key.rsplit(".", 1)[-1]
        close = [p for p in paths if p.endswith("." + last)][:1]
        if not close:
            close = difflib.get_close_matches(last, [p.rsplit(".", 1)[-1] for p in paths], n=1)
            close = [p for p in paths if close and p.endswith("." + close[0])][:1]
    return f" (did you mean '{close[0]}'?)" if close else ""


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _is_numeric(x: Any) -> bool:
    return _is_number(x) or (isinstance(x, (list, tuple)) and bool(x)
                             and all(_is_number(v) for v in x))


def _in_free_mapping(key: str) -> bool:
    """True for keys under a free-form mapping (a custom controller's params)."""
    parts = split_dotted(key)
    return len(parts) > 2 and parts[0] == "controller" and parts[1] == "params"


def _check_parameter(i: int, p: Any, base_dict: dict[str, Any], paths: Sequence[str],
                     probe: Callable[[str, Any], list[Issue]],
                     issues: list[Issue]) -> Parameter | None:
    where = f"parameters[{i}]"
    key = str(p.key)
    try:
        split_dotted(key)
    except KeyError as exc:
        issues.append(Issue(f"{where}.key", str(exc.args[0])))
        return None
    if key in ("name", "seed"):
        issues.append(Issue(f"{where}.key", f"{key!r} cannot be varied: the sweep sets it per "
                                            f"sample (output name, derived run seed)"))
        return None
    try:
        base = get_dotted(base_dict, key)
    except KeyError:
        if not _in_free_mapping(key):
            issues.append(Issue(f"{where}.key", f"expected a key of the base scenario, got "
                                                f"{key!r}{_suggest_key(key, paths)}"))
            return None
        base = None
    kind = next(k for k, cls in PARAMETER_KINDS.items() if isinstance(p, cls))
    if kind != "grid" or p.apply == "scale":
        if isinstance(base, int) and not isinstance(base, bool):
            issues.append(Issue(f"{where}.key", f"{key} is a whole number ({base}): vary it "
                                                f"with kind: grid and values"))
            return None
        if base is not None and not _is_numeric(base):
            issues.append(Issue(f"{where}.key", f"expected a key holding a number or a list "
                                                f"of numbers for a {kind} "
                                                f"{'scale' if p.apply == 'scale' else 'draw'}"
                                                f", got {_typename(base)} there"))
            return None
    if p.apply == "scale":
        if base is None:
            issues.append(Issue(f"{where}.apply", f"scale needs a base value, but {key} has "
                                                  f"none in the base scenario"))
            return None
        if kind == "grid":
            for j, v in enumerate(p.values):
                if not _is_number(v):
                    issues.append(Issue(f"{where}.values[{j}]", f"expected a number (a scale "
                                                                f"factor), got {_typename(v)}"))
    elif kind != "grid" and isinstance(base, (list, tuple)):
        # one drawn number written to a vector key: it must broadcast
        found = probe(key, base[0])
        if found:
            issues.append(Issue(f"{where}.key", f"a drawn number cannot be written to {key} "
                                                f"(a list of {len(base)}; {found[0].message}):"
                                                f" index one element, e.g. {key}[0]"))
            return None
    name = p.name or (f"{key}:scale" if p.apply == "scale" else key)
    return Parameter(name=name, key=key, kind=kind, apply=p.apply, spec=p, base=base)


def _raw_key_issues(raw: Mapping[str, Any], path: Path, known: Sequence[Issue]) -> list[Issue]:
    """Unknown parameter keys of a sweep file that failed validation elsewhere, so that every
    problem is reported at once (best effort: needs a loadable base scenario)."""
    written, params = raw.get("scenario"), raw.get("parameters")
    if not isinstance(written, str) or not isinstance(params, list):
        return []
    base_path = _resolve_base_path(written, path)
    if base_path is None:
        return []
    try:
        base_dict = scenario_to_dict(scenario_from_dict(read_yaml(base_path), str(base_path),
                                                        scenario_dir=base_path.parent))
    except ConfigError:
        return []
    paths = list(_leaf_paths(base_dict))
    out = []
    for i, p in enumerate(params):
        key = p.get("key") if isinstance(p, Mapping) else None
        where = f"parameters[{i}].key"
        if not isinstance(key, str) or any(x.path.startswith(f"parameters[{i}]") for x in known):
            continue
        try:
            get_dotted(base_dict, key)
        except KeyError:
            if not _in_free_mapping(key):
                out.append(Issue(where, f"expected a key of the base scenario, got "
                                        f"{key!r}{_suggest_key(key, paths)}"))
    return out


def _definition_hash(base_dict: Mapping[str, Any], params: Sequence[Parameter],
                     cfg: SweepConfig, name: str) -> str:
    blob = json.dumps({"base": base_dict, "parameters": [p.describe() for p in params],
                       "samples": cfg.samples, "seed": cfg.seed, "name": name,
                       "success_rmse_m": cfg.success_rmse_m}, sort_keys=True, default=list)
    return hashlib.sha256(blob.encode()).hexdigest()


def _resolve_base_path(scenario: str, sweep_path: Path) -> Path | None:
    written = Path(scenario)
    if written.is_absolute():
        return written if written.is_file() else None
    candidate = Path(os.path.normpath(sweep_path.parent / written))
    if candidate.is_file():
        return candidate
    shipped = find_scenario(scenario)
    return shipped if shipped.is_file() else None


def load_sweep(path: str | Path, *, plant: str | None = None,
               duration_s: float | None = None) -> Study:
    """Read and validate a sweep file; raises ConfigError listing every problem at once.

    plant / duration_s: override the file's (the benchmark flies one study on both plants).
    """
    path = Path(path)
    data = read_yaml(path)
    raw = dict(data)
    issues: list[Issue] = []
    grid_values: dict[int, tuple[Any, ...] | None] = {}
    params_raw = raw.get("parameters")
    if isinstance(params_raw, Mapping):
        params_raw = [params_raw]
    if isinstance(params_raw, list):
        params_raw = [dict(p) if isinstance(p, Mapping) else p for p in params_raw]
        for i, p in enumerate(params_raw):
            if isinstance(p, dict) and p.get("kind") == "grid":
                grid_values[i] = _grid_values(p.pop("values", None), f"parameters[{i}].values",
                                              issues)
        raw["parameters"] = params_raw
    cfg, build_issues = build(SweepConfig, raw)
    issues = build_issues + issues
    if issues:
        raise ConfigError(str(path), issues + _raw_key_issues(raw, path, issues))
    assert cfg is not None
    params_cfg = list(cfg.parameters)
    for i, vals in grid_values.items():
        params_cfg[i] = dataclasses.replace(params_cfg[i], values=vals)
    if plant is not None or duration_s is not None:
        cfg = dataclasses.replace(cfg, plant=plant or cfg.plant,
                                  duration_s=duration_s or cfg.duration_s)
    name = cfg.name or path.stem
    scenario_path = _resolve_base_path(str(cfg.scenario), path)
    if scenario_path is None:
        raise ConfigError(str(path), [Issue("scenario", (
            f"expected a scenario file (relative to {path.parent}) or a shipped scenario's "
            f"name, got {cfg.scenario!r}, which does not exist"))])
    scenario_dir = scenario_path.resolve().parent
    base_raw = read_yaml(scenario_path)
    base0 = scenario_from_dict(base_raw, str(scenario_path), scenario_dir=scenario_dir)
    fixed: dict[str, Any] = {}
    if cfg.plant is not None:
        fixed["plant.kind"] = cfg.plant
    if cfg.controller is not None:
        fixed["controller.kind"] = cfg.controller
    if cfg.duration_s is not None:
        fixed["duration_s"] = cfg.duration_s
    fixed.update(cfg.overrides)
    try:
        base = scenario_from_dict(scenario_to_dict(base0), str(scenario_path), fixed,
                                  scenario_dir=scenario_dir)
    except ConfigError as exc:
        where = {"plant.kind": "plant", "controller.kind": "controller",
                 "duration_s": "duration_s"}
        raise ConfigError(str(path), [Issue(
            where.get(i.path, "overrides"), f"makes the base scenario {scenario_path} "
                                            f"invalid: {i}") for i in exc.issues]) from exc
    base_dict = scenario_to_dict(base)
    paths = list(_leaf_paths(base_dict))

    def probe(key: str, value: Any) -> list[Issue]:
        try:
            scenario_from_dict(base_dict, "<probe>", {key: value}, scenario_dir=scenario_dir)
        except ConfigError as exc:
            return exc.issues
        return []

    params: list[Parameter] = []
    for i, p in enumerate(params_cfg):
        checked = _check_parameter(i, p, base_dict, paths, probe, issues)
        if checked is not None:
            params.append(checked)
    seen: dict[str, int] = {}
    for i, prm in enumerate(params):
        if prm.name in seen:
            issues.append(Issue(f"parameters[{i}].name", f"expected a unique column name, got "
                                                         f"{prm.name!r} twice (set name:)"))
        seen[prm.name] = i
    grid_sizes = tuple(len(p.spec.values) for p in params if p.kind == "grid")
    total = cfg.samples * math.prod(grid_sizes)
    if total > MAX_SAMPLES:
        issues.append(Issue("samples", f"expected at most {MAX_SAMPLES} samples in all, got "
                                       f"{cfg.samples} x grid {list(grid_sizes)} = {total}"))
    if issues:
        raise ConfigError(str(path), issues)
    return Study(path=path, name=name, config=cfg, scenario_path=scenario_path, base=base,
                 base_dict=base_dict, params=tuple(params), grid_sizes=grid_sizes, total=total,
                 definition_sha256=_definition_hash(base_dict, params, cfg, name))


# -------------------------------------------------------------------------------- sampling


def _sample_seqs(study: Study, index: int) -> tuple[np.random.SeedSequence,
                                                    np.random.SeedSequence]:
    """(draws, run seed) children of sample `index`'s SeedSequence."""
    seq = np.random.SeedSequence(study.config.seed, spawn_key=(index,))
    draws, run = seq.spawn(2)
    return draws, run


def sample_values(study: Study, index: int) -> tuple[int, dict[str, Any]]:
    """Sample `index`'s run seed and parameter values (drawn values, or scale factors), by
    column name. Pure function of (study, index)."""
    if not 0 <= index < study.total:
        raise IndexError(f"sample {index} is outside 0..{study.total - 1}")
    draws, run = _sample_seqs(study, index)
    run_seed = int(run.generate_state(1, np.uint32)[0])
    rng = np.random.default_rng(draws)
    cell = index // study.config.samples
    grid_index: list[int] = []
    for size in reversed(study.grid_sizes):  # the last grid parameter varies fastest
        cell, j = divmod(cell, size)
        grid_index.append(j)
    grid_index.reverse()
    values: dict[str, Any] = {}
    g = 0
    for p in study.params:
        s = p.spec
        if isinstance(s, GridParam):
            v = s.values[grid_index[g]]
            values[p.name] = list(v) if isinstance(v, tuple) else v
            g += 1
        elif isinstance(s, UniformParam):
            assert s.low is not None and s.high is not None
            values[p.name] = float(rng.uniform(s.low, s.high))
        else:
            assert isinstance(s, NormalParam) and s.mean is not None and s.std is not None
            x = float(rng.normal(s.mean, s.std))
            if s.clip_low is not None:
                x = max(x, s.clip_low)
            if s.clip_high is not None:
                x = min(x, s.clip_high)
            values[p.name] = x
    return run_seed, values


def _scaled(base: Any, factor: float) -> Any:
    if isinstance(base, (list, tuple)):
        return [float(b) * factor for b in base]
    return float(base) * factor


def sample_overrides(study: Study, index: int) -> tuple[int, dict[str, Any], dict[str, Any]]:
    """(run seed, values by column, dotted-key overrides) of sample `index`."""
    run_seed, values = sample_values(study, index)
    ov: dict[str, Any] = {"name": f"{study.name}-sample{index}", "seed": run_seed}
    for p in study.params:
        v = values[p.name]
        ov[p.key] = _scaled(p.base, float(v)) if p.apply == "scale" else v
    return run_seed, values, ov


def sample_scenario(study: Study, index: int) -> Scenario:
    """Sample `index`'s scenario; ConfigError when its parameters make an invalid scenario."""
    _, _, ov = sample_overrides(study, index)
    return scenario_from_dict(study.base_dict, f"{study.path} sample {index}", ov,
                              scenario_dir=study.scenario_path.resolve().parent)


# ------------------------------------------------------------------------------ rows, CSV

#: (CSV column, path into the metrics dict)
METRIC_COLUMNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("t_end_s", ("t_end_s",)),
    ("position_rmse_m", ("position_rmse_m", "norm")),
    ("position_rmse_x_m", ("position_rmse_m", "x")),
    ("position_rmse_y_m", ("position_rmse_m", "y")),
    ("position_rmse_z_m", ("position_rmse_m", "z")),
    ("position_max_error_m", ("position_max_error_m", "norm")),
    ("attitude_rmse_roll_rad", ("attitude_rmse_rad", "roll")),
    ("attitude_rmse_pitch_rad", ("attitude_rmse_rad", "pitch")),
    ("attitude_rmse_yaw_rad", ("attitude_rmse_rad", "yaw")),
    ("force_rms_N", ("control", "force_rms_N")),
    ("torque_rms_Nm", ("control", "torque_rms_Nm")),
    ("saturation_fraction", ("control", "saturation_fraction")),
    ("mpc_fallbacks", ("mpc", "fallbacks")),
)


def _dig(m: Mapping[str, Any] | None, path: tuple[str, ...]) -> Any:
    node: Any = m
    for k in path:
        if not isinstance(node, Mapping):
            return None
        node = node.get(k)
    return node


def _row(study: Study, index: int, seed: int, values: Mapping[str, Any], status: str,
         reason: str, metrics: Mapping[str, Any] | None) -> dict[str, Any]:
    row: dict[str, Any] = {"sample": index, "seed": seed, "params": dict(values),
                           "status": status, "reason": reason}
    for col, path in METRIC_COLUMNS:
        row[col] = _dig(metrics, path)
    thr = study.config.success_rmse_m
    rmse = row["position_rmse_m"]
    row["success"] = bool(status == "completed" and (thr is None or (rmse is not None
                                                                      and rmse <= thr)))
    return row


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return str(v)


def csv_text(study: Study, rows: Sequence[Mapping[str, Any]]) -> str:
    """The CSV of `rows` sorted by sample index (no wall-clock columns)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = [p.name for p in study.params]
    w.writerow(["sample", "seed", *names, "status", "success", "reason",
                *[c for c, _ in METRIC_COLUMNS]])
    for r in sorted(rows, key=lambda r: int(r["sample"])):
        w.writerow([_cell(r["sample"]), _cell(r["seed"]),
                    *[_cell(r["params"].get(n)) for n in names],
                    _cell(r["status"]), _cell(r["success"]), _cell(r["reason"]),
                    *[_cell(r.get(c)) for c, _ in METRIC_COLUMNS]])
    return buf.getvalue()


# ------------------------------------------------------------------------------ analysis


def _ranks(x: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    return np.asarray(rankdata(x), float)


def failure_dependence(study: Study, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per parameter, how well its value separates failures from successes.

    Numeric parameters: the rank-based AUC (Mann-Whitney U / (n_fail n_ok), ties at mid-rank)
    of value vs failure: 0.5 means no dependence, 1 failures at the high values, 0 at the low
    ones; strength = |AUC - 0.5|. Other parameters: the failure rate per value.
    """
    fail = np.array([not r["success"] for r in rows], bool)
    n_fail, n_ok = int(fail.sum()), int((~fail).sum())
    out: dict[str, Any] = {"failures": n_fail, "successes": n_ok, "parameters": [],
                           "strongest": None}
    if n_fail == 0:
        out["note"] = "no failures"
        return out
    if n_ok == 0:
        out["note"] = "every sample failed: nothing to compare the failures with"
        return out
    out["note"] = ""
    entries: list[dict[str, Any]] = []
    for p in study.params:
        vals = [r["params"].get(p.name) for r in rows]
        if all(_is_number(v) for v in vals):
            x = np.array(vals, float)
            rk = _ranks(x)
            auc = (float(rk[fail].sum()) - n_fail * (n_fail + 1) / 2) / (n_fail * n_ok)
            entries.append({"name": p.name, "auc": auc, "strength": abs(auc - 0.5),
                            "direction": ("failures at high values" if auc > 0.5 else
                                          "failures at low values" if auc < 0.5 else "none"),
                            "failed_median": float(np.median(x[fail])),
                            "ok_median": float(np.median(x[~fail]))})
        else:
            rates: dict[str, list[int]] = {}
            for v, f in zip(vals, fail, strict=True):
                rates.setdefault(json.dumps(v), [0, 0])
                rates[json.dumps(v)][0] += int(f)
                rates[json.dumps(v)][1] += 1
            by_value = {k: n / m for k, (n, m) in rates.items()}
            entries.append({"name": p.name, "auc": None,
                            "strength": (max(by_value.values()) - min(by_value.values())) / 2,
                            "direction": "categorical", "failure_rate_by_value": by_value})
    entries.sort(key=lambda e: (-e["strength"], e["name"]))
    out["parameters"] = entries
    out["strongest"] = entries[0]["name"] if entries and entries[0]["strength"] > 0 else None
    return out


def _rmse_dependence(study: Study, rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Spearman rank correlation of each numeric parameter with the RMSE (completed rows)."""
    ok = [r for r in rows if r["status"] == "completed" and r["position_rmse_m"] is not None]
    out: list[dict[str, Any]] = []
    if len(ok) < 3:
        return out
    y = _ranks(np.array([r["position_rmse_m"] for r in ok], float))
    for p in study.params:
        vals = [r["params"].get(p.name) for r in ok]
        if not all(_is_number(v) for v in vals):
            continue
        x = _ranks(np.array(vals, float))
        if np.std(x) == 0 or np.std(y) == 0:
            rho = None
        else:
            rho = float(np.corrcoef(x, y)[0, 1])
        out.append({"name": p.name, "spearman": rho})
    out.sort(key=lambda e: -abs(e["spearman"] or 0.0))
    return out


def _percentiles(xs: Sequence[float]) -> dict[str, Any]:
    if not xs:
        return {"n": 0, "p50": None, "p90": None, "p99": None, "max": None}
    a = np.asarray(xs, float)
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)),
            "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def summarize(study: Study, rows: Sequence[Mapping[str, Any]], timing: Mapping[str, Any],
              files: Mapping[str, str], command: str) -> dict[str, Any]:
    """The summary dict (JSON) of a finished sweep."""
    rows = sorted(rows, key=lambda r: int(r["sample"]))
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    n_ok = sum(bool(r["success"]) for r in rows)
    completed = [r for r in rows if r["status"] == "completed"]
    thr = study.config.success_rmse_m
    refly = f"{command} --sample"

    def case(r: Mapping[str, Any]) -> dict[str, Any]:
        return {"sample": r["sample"], "status": r["status"], "reason": r["reason"],
                "position_rmse_m": r["position_rmse_m"], "t_end_s": r["t_end_s"],
                "params": r["params"], "command": f"{refly} {r['sample']}"}

    order = {s: i for i, s in enumerate(("error", "invalid", "diverged", "completed"))}
    failures = sorted((r for r in rows if not r["success"]),
                      key=lambda r: (order[r["status"]], r["t_end_s"] or 0.0, r["sample"]))
    worst_completed = sorted(completed, key=lambda r: (-(r["position_rmse_m"] or 0.0),
                                                       r["sample"]))
    from fwa_mj.manifest import build_manifest

    return {
        "sweep_summary_version": SUMMARY_VERSION,
        "sweep": study.name,
        "description": study.config.description,
        "sweep_file": str(study.path),
        "base_scenario": str(study.scenario_path),
        "plant": study.base.plant.kind,
        "controller": study.base.controller.kind,
        "duration_s": study.base.duration_s,
        "samples": study.total,
        "seed": study.config.seed,
        "definition_sha256": study.definition_sha256,
        "parameters": [p.describe() for p in study.params],
        "counts": counts,
        "success": {"criterion": "completed" + (f" and position RMSE <= {thr:g} m"
                                                if thr is not None else ""),
                    "successes": n_ok, "rate": n_ok / len(rows) if rows else None},
        "position_rmse_m": _percentiles([r["position_rmse_m"] for r in completed
                                         if r["position_rmse_m"] is not None]),
        "position_max_error_m": _percentiles([r["position_max_error_m"] for r in completed
                                              if r["position_max_error_m"] is not None]),
        "worst_failures": [case(r) for r in failures[:study.config.worst]],
        "worst_completed": [case(r) for r in worst_completed[:study.config.worst]],
        "failure_dependence": failure_dependence(study, rows),
        "rmse_dependence": _rmse_dependence(study, rows),
        "timing": dict(timing),
        "files": dict(files),
        "base_manifest": build_manifest(study.base, study.scenario_path),
    }


def _g(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _params_text(params: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {_g(v)}" for k, v in params.items()) or "-"


def summary_markdown(s: Mapping[str, Any]) -> str:
    """The summary as Markdown (also what the CLI prints)."""
    c, succ = s["counts"], s["success"]
    lines = [f"## Sweep {s['sweep']}: {s['samples']} samples",
             "",
             f"{s['description']}  ",
             f"Base scenario `{s['base_scenario']}` on plant {s['plant']}, controller "
             f"{s['controller']}, {s['duration_s']:g} s per sample, seed {s['seed']}.",
             "",
             f"**Success** ({succ['criterion']}): {succ['successes']}/{s['samples']} = "
             f"{100 * (succ['rate'] or 0):.1f} %; " + ", ".join(f"{c[k]} {k}" for k in STATUSES)
             + ".",
             ""]
    pr = s["position_rmse_m"]
    lines += ["| position RMSE over completed samples (m) | p50 | p90 | p99 | max |",
              "|---|---|---|---|---|",
              f"| {pr['n']} samples | {_g(pr['p50'])} | {_g(pr['p90'])} | {_g(pr['p99'])} | "
              f"{_g(pr['max'])} |", ""]
    fd = s["failure_dependence"]
    lines.append("### What the failures depend on")
    lines.append("")
    if fd["note"]:
        lines += [fd["note"].capitalize() + ".", ""]
    else:
        lines += ["Rank AUC of each parameter's value against failure (0.5: no dependence; "
                  "strength = |AUC - 0.5|).", "",
                  "| parameter | AUC | strength | direction | median (failed / ok) |",
                  "|---|---|---|---|---|"]
        for e in fd["parameters"]:
            if e["auc"] is None:
                rates = ", ".join(f"{k}: {100 * v:.0f} %"
                                  for k, v in e["failure_rate_by_value"].items())
                lines.append(f"| {e['name']} | - | {_g(e['strength'], 3)} | failure rate "
                             f"{rates} | - |")
            else:
                lines.append(f"| {e['name']} | {e['auc']:.3f} | {e['strength']:.3f} | "
                             f"{e['direction']} | {_g(e['failed_median'])} / "
                             f"{_g(e['ok_median'])} |")
        lines.append("")
    rd = [e for e in s["rmse_dependence"] if e["spearman"] is not None]
    if rd:
        lines += ["### What the RMSE depends on (completed samples)", "",
                  "| parameter | Spearman rank correlation with the position RMSE |",
                  "|---|---|"]
        lines += [f"| {e['name']} | {e['spearman']:+.3f} |" for e in rd]
        lines.append("")
    for title, key in (("Worst failures", "worst_failures"),
                       ("Highest RMSE among completed samples", "worst_completed")):
        cases = s[key]
        if not cases:
            continue
        lines += [f"### {title}", "", "| sample | status | RMSE (m) | parameters | reason | "
                  "refly |", "|---|---|---|---|---|---|"]
        for w in cases:
            lines.append(f"| {w['sample']} | {w['status']} | {_g(w['position_rmse_m'])} | "
                         f"{_params_text(w['params'])} | {w['reason'] or '-'} | "
                         f"`{w['command']}` |")
        lines.append("")
    t = s["timing"]
    lines += ["### Timing", "",
              f"{t['samples_flown']} samples flown in {t['wall_s']:.1f} s on {t['backend']} "
              f"({t['workers']} workers): {_g(t['samples_per_minute'], 3)} samples/min"
              + (f"; {t['resumed_rows']} rows resumed from the journal" if t['resumed_rows']
                 else "") + ".", ""]
    return "\n".join(lines)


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


_STOP_EVENT: Any = None  # a multiprocessing Event in pool workers, None elsewhere


def _worker_init(stop_event: Any) -> None:
    """Pool worker start-up: Ctrl-C is the parent's business (it sets `stop_event`)."""
    global _STOP_EVENT
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _STOP_EVENT = stop_event
    with contextlib.suppress(ImportError):
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)


def _run_task(task: _Task, stop: Callable[[], bool] | None = None) -> _Outcome:
    """Fly one sample (in a worker, a Dask task or in-process). Never raises."""
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.sim import simulate

    if stop is None and _STOP_EVENT is not None:
        stop = _STOP_EVENT.is_set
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
    return {"journal": out / f"{name}.rows.jsonl", "csv": out / f"{name}.csv",
            "summary_json": out / f"{name}.summary.json",
            "summary_md": out / f"{name}.summary.md"}


def _journal_header(study: Study) -> dict[str, Any]:
    return {"fwa_mj_sweep_journal": JOURNAL_VERSION, "sweep": study.name,
            "definition_sha256": study.definition_sha256, "samples": study.total}


def _read_journal(study: Study, path: Path) -> tuple[dict[int, dict[str, Any]], list[str]]:
    """Rows already finished (by index) and the journal's intact lines."""
    lines = path.read_text(encoding="utf-8").splitlines()
    try:
        header = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or "fwa_mj_sweep_journal" not in header:
        raise OutputError(f"{path}: not a fwa-mj sweep journal; use --force to start over")
    if header.get("definition_sha256") != study.definition_sha256:
        raise OutputError(f"{path}: the journal belongs to another definition of this sweep "
                          f"(the sweep or its base scenario changed since it was started); "
                          f"use --force to start over")
    rows: dict[int, dict[str, Any]] = {}
    good = [lines[0]]
    for line in lines[1:]:
        try:
            entry = json.loads(line)
            row = entry["row"]
            index = int(row["sample"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            continue  # a line cut short by a kill: that sample flies again
        if 0 <= index < study.total and index not in rows:
            rows[index] = entry
            good.append(line)
    return rows, good


class _Journal:
    def __init__(self, path: Path, lines: Sequence[str]):
        self.path = path
        atomic_write_text(path, "".join(line + "\n" for line in lines))
        self._fh: TextIO = open(path, "a", encoding="utf-8")  # noqa: SIM115 - long-lived

    def append(self, row: Mapping[str, Any], wall_s: float) -> None:
        self._fh.write(json.dumps({"row": row, "wall_s": wall_s}, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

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
              command: str | None = None) -> SweepOutcome:
    """Fly every sample of `study` not yet in the journal and write CSV and summary.

    workers: local processes (default: the CPUs; 1 flies in this process). scheduler: a Dask
    scheduler address (tcp://host:8786) to send the same tasks to instead. resume: continue
    the journal of an interrupted run; force: start over. Without either, existing results are
    refused (OutputError). stop() true ends the sweep early: finished rows stay in the journal,
    samples in flight are dropped (they fly again on --resume); the outcome is not complete.
    progress(done, total, failed, eta_s) after every row. command: how the summary's refly
    commands start (default ``fwa-mj sweep <sweep file>``).
    The returned timing dict holds wall_s, samples_flown, samples_per_minute, workers, backend.
    """
    files = sweep_paths(study.name, out)
    if resume and force:
        raise OutputError("--resume and --force contradict each other: choose one")
    # --resume may rewrite the CSV and summary; nothing ever overwrites an input file
    check_targets(files.values(), force or resume, [study.path, study.scenario_path])
    done_entries: dict[int, dict[str, Any]] = {}
    lines = [json.dumps(_journal_header(study))]
    if resume and files["journal"].exists():
        done_entries, lines = _read_journal(study, files["journal"])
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
        row = _row(study, o.index, seed, values, o.status, o.reason, o.metrics)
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
            _run_pool(n_workers, tasks(), land, stop_fn)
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
        atomic_write_text(files["csv"], csv_text(study, all_rows))
        summary = summarize(study, all_rows, timing,
                            {k: str(v) for k, v in files.items()},
                            command or f"fwa-mj sweep {study.path}")
        atomic_write_json(files["summary_json"], summary)
        atomic_write_text(files["summary_md"], summary_markdown(summary))
    return SweepOutcome(study, all_rows, complete, files, summary, timing)


_Land = Callable[[_Outcome], None]


def _warm_up() -> int:
    """First call in a new worker: import the flight modules while the parent is still
    sampling, and prove the worker started."""
    import fwa_mj.control.ladrc_mpc  # noqa: F401
    import fwa_mj.control.pid  # noqa: F401
    import fwa_mj.metrics  # noqa: F401
    import fwa_mj.plants.reduced  # noqa: F401
    import fwa_mj.sim  # noqa: F401

    return os.getpid()


def _drive(executor: cf.Executor, tasks: Iterator[_Task], land: _Land,
           stop: Callable[[], bool], max_inflight: int,
           on_stop: Callable[[], None]) -> tuple[list[_Task], list[_Task]]:
    """Keep up to `max_inflight` tasks submitted and land results as they come.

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
            while len(inflight) < max_inflight and not stopping:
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


def _run_pool(n_workers: int, tasks: Iterator[_Task], land: _Land,
              stop: Callable[[], bool]) -> None:
    """Spawned worker processes (safe beside threads, MuJoCo and numba), all started at once
    while the parent still samples.

    A worker that dies (a crash in native code) breaks the pool: it is rebuilt, the samples
    that were in flight are flown again one at a time, and the one that kills its worker a
    second time becomes an error row; the sweep goes on.
    """
    ctx = multiprocessing.get_context("spawn")
    event = ctx.Event()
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
                pings = [pool.submit(_warm_up) for _ in range(size)]
                crashed, unsent = _drive(pool, batch, land, stop,
                                         1 if isolate else 2 * size, event.set)
                if crashed and not any(f.done() and not f.cancelled() and f.exception() is None
                                       for f in pings):
                    raise SweepRunError(
                        "the worker processes die before flying any sample (their error is "
                        "printed above; usual causes: a main script without the "
                        "`if __name__ == \"__main__\":` guard that spawned processes need, or "
                        "code read from stdin); --workers 1 flies the sweep in this process")
            except BaseException:
                event.set()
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


def _run_dask(address: str, tasks: Iterator[_Task], land: _Land,
              stop: Callable[[], bool]) -> int:
    client = _dask_client(address)
    try:
        n = max(1, sum(client.nthreads().values()))
        executor = client.get_executor(pure=False)
        _drive(executor, tasks, land, stop, 2 * n, lambda: None)
        executor.shutdown(wait=False)
        return n
    finally:
        client.close()


# ------------------------------------------------------------------------------ one sample


def fly_sample(study: Study, index: int, out: Path, *, force: bool = False,
               record: bool = True, progress: Callable[[float, float], None] | None = None,
               stop: Callable[[], bool] | None = None) -> tuple[Any, dict[str, Any], Any,
                                                                 dict[str, Any]]:
    """Fly sample `index` alone as a normal run with its files (`fwa-mj sweep --sample K`):
    returns (RunResult, metrics, RunFiles, parameter values). ConfigError when its parameters
    make an invalid scenario."""
    from fwa_mj.jobs import fly_and_write

    if not 0 <= index < study.total:
        raise ConfigError(str(study.path), [Issue("", (
            f"--sample {index}: expected a sample index in 0..{study.total - 1}"))])
    _, values = sample_values(study, index)
    sc = sample_scenario(study, index)
    res, metrics, files = fly_and_write(sc, out, scenario_path=study.scenario_path,
                                        inputs=[study.path, study.scenario_path], force=force,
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
