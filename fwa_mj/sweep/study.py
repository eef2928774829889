"""The sweep file and its samples: schema, loading and validation, parameters, sampling.

A sweep file (see :mod:`fwa_mj.sweep`) is read into a :class:`Study` by :func:`load_sweep`;
sample i's parameter values, run seed and scenario are pure functions of (study, i).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtri

from fwa_mj.config import ControllerConfig, PlantConfig, Scenario
from fwa_mj.outputs import MAX_NAME_CHARS, name_problem
from fwa_mj.registry import CONTROLLERS, PLANTS
from fwa_mj.scenario import (
    component_slots,
    find_scenario,
    get_dotted,
    read_yaml,
    scenario_from_dict,
    scenario_to_dict,
    split_dotted,
    unflown_defaults,
)
from fwa_mj.schema import (
    ConfigError,
    Issue,
    as_number,
    build,
    choice,
    integer,
    json_schema,
    mapping,
    num,
    tagged_list,
    text,
    typename,
)

__all__ = ["SweepConfig", "UniformParam", "NormalParam", "GridParam", "PARAMETER_KINDS",
           "Parameter", "Study", "load_sweep", "sample_seqs", "sample_values",
           "sample_overrides", "sample_scenario", "is_number", "MAX_SAMPLES", "SAMPLING",
           "sweep_json_schema"]

MAX_SAMPLES = 1_000_000
#: a sample's scenario is named <sweep>-sample<index>; a sweep's name leaves room for it
SAMPLE_SUFFIX = "-sample"
SAMPLE_SUFFIX_MAX = f"{SAMPLE_SUFFIX}{MAX_SAMPLES - 1}"

#: how the uniform and normal parameters are drawn (README "Sweeps"): independent draws per
#: sample, or one space-filling design (scipy.stats.qmc) per grid cell
SAMPLING = ("random", "latin_hypercube", "sobol")


# --------------------------------------------------------------------------- the file format


def _check_required(obj: Any, names: Sequence[str]) -> list[tuple[str, str]]:
    return [(n, "expected a value, got nothing") for n in names if getattr(obj, n) is None]


_APPLY_DOC = ("set: the drawn value replaces the base value; scale: it multiplies the base "
              "value (every element of a vector)")


@dataclass(frozen=True)
class UniformParam:
    """Uniform draw on [low, high)."""

    required_keys: ClassVar[tuple[str, ...]] = ("key", "low", "high")

    key: str | None = text(None, "dotted scenario key, e.g. plant.mass_scale or "
                           "disturbance.force[0].amplitude", nullable=True)
    low: float | None = num(None, "lower bound", nullable=True)
    high: float | None = num(None, "upper bound (>= low)", nullable=True)
    apply: str = choice("set", _APPLY_DOC, ("set", "scale"))
    name: str | None = text(None, "CSV column name (default: the key, or key:scale)",
                            nullable=True)

    def check(self) -> list[tuple[str, str]]:
        out = _check_required(self, self.required_keys)
        if self.low is not None and self.high is not None and self.high < self.low:
            out.append(("high", f"expected a value >= low = {self.low:g}, got {self.high:g}"))
        return out


@dataclass(frozen=True)
class NormalParam:
    """Gaussian draw, optionally clipped to [clip_low, clip_high]."""

    required_keys: ClassVar[tuple[str, ...]] = ("key", "mean", "std")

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
        out = _check_required(self, self.required_keys)
        if (self.clip_low is not None and self.clip_high is not None
                and self.clip_high < self.clip_low):
            out.append(("clip_high", f"expected a value >= clip_low = {self.clip_low:g}, got "
                                     f"{self.clip_high:g}"))
        return out


@dataclass(frozen=True)
class GridParam:
    """Every value in turn (a grid axis; several grid parameters span their product)."""

    required_keys: ClassVar[tuple[str, ...]] = ("key", "values")

    key: str | None = text(None, "dotted scenario key", nullable=True)
    apply: str = choice("set", _APPLY_DOC, ("set", "scale"))
    name: str | None = text(None, "CSV column name (default: the key, or key:scale)",
                            nullable=True)
    # `values` (a list of numbers, strings, booleans, nulls or number lists) is read by
    # load_sweep itself: the schema has no "list of anything" kind.
    values: tuple[Any, ...] = field(default=())

    def check(self) -> list[tuple[str, str]]:
        return _check_required(self, ("key",))  # values: checked by load_sweep


PARAMETER_KINDS = {"uniform": UniformParam, "normal": NormalParam, "grid": GridParam}


def _options(cls: Any, name: str) -> tuple[str, ...]:
    spec = {f.name: f for f in dataclasses.fields(cls)}[name].metadata["spec"]
    return spec.choices()


@dataclass(frozen=True)
class SweepConfig:
    """A sweep file."""

    required_keys: ClassVar[tuple[str, ...]] = ("scenario",)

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
    sampling: str = choice("random", "how uniform and normal parameters are drawn: random "
                           "(independent draws), latin_hypercube or sobol (one scrambled "
                           "scipy.stats.qmc design of `samples` points per grid cell; sobol "
                           "needs a power-of-two samples)", SAMPLING)
    success_rmse_m: float | None = num(None, "a completed sample whose position RMSE norm "
                                       "exceeds this also counts as a failure (null: only "
                                       "completion counts)", "m", lo=0, lo_open=True,
                                       nullable=True)
    worst: int = integer(5, "worst failures and worst completed samples listed in the summary",
                         lo=0, hi=1000)
    parameters: tuple[object, ...] = tagged_list("the parameters to vary", PARAMETER_KINDS)

    def check(self) -> list[tuple[str, str]]:
        out = _check_required(self, self.required_keys)
        if self.sampling == "sobol" and self.samples & (self.samples - 1):
            up = 1 << (self.samples - 1).bit_length()
            out.append(("samples", f"expected a power of two for sampling: sobol (a Sobol' "
                                   f"design is balanced only at 2^m points), got "
                                   f"{self.samples}; use {up // 2 or 1} or {up}, or "
                                   f"sampling: latin_hypercube"))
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
    #: the components the samples fly, by slot (the base's, and every value of a grid over a
    #: kind): a flat key of one of them is set back to its default in the samples that fly
    #: another (fwa_mj.scenario.unflown_defaults)
    flown: Mapping[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)


def _grid_values(raw: Any, path: str, issues: list[Issue]) -> tuple[Any, ...] | None:
    if not isinstance(raw, list) or not raw:
        issues.append(Issue(path, f"expected a non-empty list of values, got "
                                  f"{'nothing' if raw is None else typename(raw)}"))
        return None
    out: list[Any] = []
    for i, v in enumerate(raw):
        where = f"{path}[{i}]"
        if isinstance(v, str) and as_number(v) is not None:
            v = as_number(v)  # YAML 1.1 reads 1e-3 (no dot) as a string
        if v is None or isinstance(v, bool) or (isinstance(v, str) and v.strip()):
            out.append(v)
        elif isinstance(v, (int, float)):
            if not math.isfinite(v):
                issues.append(Issue(where, f"expected a finite number, got {typename(v)}"))
            out.append(v)
        elif isinstance(v, list) and v and all(
                as_number(x) is not None and math.isfinite(float(x)) for x in v):
            out.append(tuple(v))
        else:
            issues.append(Issue(where, f"expected a number, a string, true/false, null or a "
                                       f"list of finite numbers, got {typename(v)}"))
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


def is_number(x: Any) -> bool:
    """A number (int or float), not a boolean."""
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _is_numeric(x: Any) -> bool:
    return is_number(x) or (isinstance(x, (list, tuple)) and bool(x)
                            and all(is_number(v) for v in x))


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
                                                f", got {typename(base)} there"))
            return None
    if p.apply == "scale":
        if base is None:
            issues.append(Issue(f"{where}.apply", f"scale needs a base value, but {key} has "
                                                  f"none in the base scenario"))
            return None
        if kind == "grid":
            for j, v in enumerate(p.values):
                if not is_number(v):
                    issues.append(Issue(f"{where}.values[{j}]", f"expected a number (a scale "
                                                                f"factor), got {typename(v)}"))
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
    definition: dict[str, Any] = {
        "base": base_dict, "parameters": [p.describe() for p in params],
        "samples": cfg.samples, "seed": cfg.seed, "name": name,
        "success_rmse_m": cfg.success_rmse_m}
    if cfg.sampling != "random":  # absent for random: older journals keep their hash
        definition["sampling"] = cfg.sampling
    blob = json.dumps(definition, sort_keys=True, default=list)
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


def _flown_kinds(params_cfg: Sequence[Any], fixed: Mapping[str, Any]) -> dict[str, list[str]]:
    """The components a sweep's samples fly, by slot, besides the base's own: every value of
    a grid over a kind, and a kind the sweep or the command line fixes."""
    flown: dict[str, list[str]] = {slot: [] for slot in component_slots()}
    for p in params_cfg:
        slot, _, rest = str(p.key).partition(".")
        if isinstance(p, GridParam) and rest == "kind" and slot in flown:
            flown[slot] += [v for v in p.values or () if isinstance(v, str)]
    for dotted, value in fixed.items():
        slot, _, rest = dotted.partition(".")
        if rest == "kind" and slot in flown and isinstance(value, str):
            flown[slot].append(value)
    return flown


def _read_config(path: Path, plant: str | None, duration_s: float | None,
                 samples: int | None, data: Mapping[str, Any] | None = None
                 ) -> tuple[SweepConfig, list[Any]]:
    """The sweep file's validated SweepConfig (with load_sweep's plant, duration_s and samples
    applied) and its parameters, grid values read by :func:`_grid_values`; ConfigError
    listing every problem. data: the file's contents already read (None: read `path`)."""
    data = read_yaml(path) if data is None else data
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
    if samples is not None:
        cfg = dataclasses.replace(cfg, samples=samples)
    return cfg, params_cfg


def _fixed_overrides(cfg: SweepConfig, overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """What every sample sets on the base scenario: the sweep's plant, controller, duration
    and overrides, then the command line's --set."""
    fixed: dict[str, Any] = {}
    if cfg.plant is not None:
        fixed["plant.kind"] = cfg.plant
    if cfg.controller is not None:
        fixed["controller.kind"] = cfg.controller
    if cfg.duration_s is not None:
        fixed["duration_s"] = cfg.duration_s
    fixed.update(cfg.overrides)
    fixed.update(overrides or {})
    return fixed


def load_sweep(path: str | Path, *, plant: str | None = None,
               duration_s: float | None = None,
               overrides: Mapping[str, Any] | None = None,
               samples: int | None = None, data: Mapping[str, Any] | None = None) -> Study:
    """Read and validate a sweep file; raises ConfigError listing every problem at once.

    plant / duration_s: override the file's (the benchmark flies one study on both plants).
    overrides: dotted keys of the base scenario set after the file's own `overrides`
    (the command line's --set). samples: replaces the file's `samples` (--samples).
    data: the file's contents already read (a sweep written in code, as the Gymnasium
    environments' randomisation is, fwa_mj.envs.task); `path` then only names it in messages,
    anchors a relative `scenario:` and gives the default name.
    """
    path = Path(path)
    cfg, params_cfg = _read_config(path, plant, duration_s, samples, data)
    issues: list[Issue] = []
    name = cfg.name or path.stem
    problem = name_problem(name, MAX_NAME_CHARS - len(SAMPLE_SUFFIX_MAX))
    if problem is not None:
        raise ConfigError(str(path), [Issue("name", problem + (
            "" if cfg.name else " (the file's stem, since the file sets no name)"))])
    scenario_path = _resolve_base_path(str(cfg.scenario), path)
    if scenario_path is None:
        raise ConfigError(str(path), [Issue("scenario", (
            f"expected a scenario file (relative to {path.parent}) or a shipped scenario's "
            f"name, got {cfg.scenario!r}, which does not exist"))])
    scenario_dir = scenario_path.resolve().parent
    base_raw = read_yaml(scenario_path)
    fixed = _fixed_overrides(cfg, overrides)
    flown = _flown_kinds(params_cfg, fixed)
    base0 = scenario_from_dict(base_raw, str(scenario_path), scenario_dir=scenario_dir,
                               also_flown=flown)
    for slot in flown:
        flown[slot] = list(dict.fromkeys([getattr(base0, slot).kind, *flown[slot]]))
    try:
        base = scenario_from_dict(scenario_to_dict(base0), str(scenario_path), fixed,
                                  scenario_dir=scenario_dir, also_flown=flown)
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
            scenario_from_dict(base_dict, "<probe>", {key: value}, scenario_dir=scenario_dir,
                               also_flown=flown)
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
                 definition_sha256=_definition_hash(base_dict, params, cfg, name),
                 flown={slot: tuple(names) for slot, names in flown.items()})


# -------------------------------------------------------------------------------- sampling


def sample_seqs(study: Study, index: int) -> tuple[np.random.SeedSequence,
                                                   np.random.SeedSequence]:
    """(draws, run seed) children of sample `index`'s SeedSequence."""
    seq = np.random.SeedSequence(study.config.seed, spawn_key=(index,))
    draws, run = seq.spawn(2)
    return draws, run


@functools.lru_cache(maxsize=8)
def _design(method: str, seed: int, cell: int, n: int, d: int) -> NDArray[np.float64]:
    """The (n, d) scrambled QMC design of one grid cell, points in [0, 1)^d.

    A pure function of its arguments: any process (a worker, ``--sample K``) rebuilds the
    same design and takes its row. Seeded from the sweep's SeedSequence with a spawn key past
    every sample index (index < MAX_SAMPLES), so it never shares a stream with a sample."""
    from scipy.stats import qmc

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(MAX_SAMPLES + cell,)))
    engine = (qmc.LatinHypercube(d, seed=rng) if method == "latin_hypercube"
              else qmc.Sobol(d, seed=rng))
    return engine.random(n)


#: keeps a normal parameter's inverse CDF finite at a design point on 0
_U_EDGE = 2.0 ** -53


def _unit_draws(study: Study, index: int) -> Iterator[float]:
    """The unit-interval numbers behind sample `index`'s uniform and normal parameters, in
    parameter order: row (index mod samples) of its grid cell's design (nothing when the
    sampling is random)."""
    cfg = study.config
    d = sum(1 for p in study.params if p.kind != "grid")
    if cfg.sampling == "random" or d == 0:
        return iter(())
    design = _design(cfg.sampling, cfg.seed, index // cfg.samples, cfg.samples, d)
    return iter(design[index % cfg.samples].tolist())


def sample_values(study: Study, index: int) -> tuple[int, dict[str, Any]]:
    """Sample `index`'s run seed and parameter values (drawn values, or scale factors), by
    column name. Pure function of (study, index).

    sampling: random draws each sample from its own generator (uniform, normal); a QMC design
    (latin_hypercube, sobol) maps row k of the cell's design through each parameter's inverse
    CDF: low + u (high - low), mean + std Phi^-1(u), then the clip."""
    if not 0 <= index < study.total:
        raise IndexError(f"sample {index} is outside 0..{study.total - 1}")
    draws, run = sample_seqs(study, index)
    run_seed = int(run.generate_state(1, np.uint32)[0])
    rng = np.random.default_rng(draws)
    unit = _unit_draws(study, index)
    qmc_design = study.config.sampling != "random"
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
            if qmc_design:
                values[p.name] = s.low + next(unit) * (s.high - s.low)
            else:
                values[p.name] = float(rng.uniform(s.low, s.high))
        else:
            assert isinstance(s, NormalParam) and s.mean is not None and s.std is not None
            if qmc_design:
                u = min(max(next(unit), _U_EDGE), 1.0 - _U_EDGE)
                x = s.mean + s.std * float(ndtri(u))
            else:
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
    ov: dict[str, Any] = {"name": f"{study.name}{SAMPLE_SUFFIX}{index}", "seed": run_seed}
    for p in study.params:
        v = values[p.name]
        ov[p.key] = _scaled(p.base, float(v)) if p.apply == "scale" else v
    return run_seed, values, ov


def sample_scenario(study: Study, index: int) -> Scenario:
    """Sample `index`'s scenario, as it flies; ConfigError when its parameters make an invalid
    scenario. The flat keys of the study's other components are set back to their defaults
    (:attr:`Study.flown`)."""
    _, _, ov = sample_overrides(study, index)
    kinds = {slot: str(ov.get(f"{slot}.kind", getattr(study.base, slot).kind))
             for slot in study.flown}
    ov.update(unflown_defaults(kinds, study.flown))
    return scenario_from_dict(study.base_dict, f"{study.path} sample {index}", ov,
                              scenario_dir=study.scenario_path.resolve().parent,
                              also_flown=study.flown)


# ------------------------------------------------------------------------------ JSON Schema


def sweep_json_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of the sweep file format, from :class:`SweepConfig`'s specs
    (:func:`fwa_mj.schema.json_schema`), with what load_sweep reads itself: a grid's `values`
    and the registered names `plant` and `controller` accept."""
    out = json_schema(SweepConfig, title="fwa-mj sweep file")
    defs = out["$defs"]
    number = {"anyOf": [{"type": "number"}, {"$ref": "#/$defs/number_text"}]}
    defs["GridParam.grid"]["properties"]["values"] = {
        "type": "array", "minItems": 1,
        "items": {"anyOf": [number, {"type": "string", "pattern": r"\S"}, {"type": "boolean"},
                            {"type": "null"}, {"type": "array", "minItems": 1, "items": number}]},
        "description": "the grid axis: numbers, strings, true/false, null or number lists"}
    for key, registry in (("plant", PLANTS), ("controller", CONTROLLERS)):
        prop = out["properties"][key]
        prop["anyOf"] = [{"enum": list(registry.names())}, {"type": "null"}]
    return out
