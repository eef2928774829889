"""Code named by a scenario runs only when the user says so (README "Security").

A scenario file is data, except where it names Python code: ``controller: {kind: custom,
entry: "file.py:Class"}`` makes the rig import that file or module and run it with the user's
rights. A scenario, sweep or manifest from someone else is therefore like a script from them.
Each component declares the code a scenario makes it import (``ControllerComponent.code``,
``PlantComponent.code``); the CLI asks :func:`scenario_code` and refuses to fly a file that
names code unless the command line says ``--allow-code`` (:func:`require_code_allowed`).
A component registered by an installed package (the ``fwa_mj.controllers`` / ``fwa_mj.plants``
entry points) is flown by its ``kind`` and names no code in the scenario: the user chose to
install it, so it needs no flag.

:func:`inspect_code` imports (without flying) the code a scenario names, for ``fwa-mj validate
--allow-code``: the class must exist and implement the controller protocol.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fwa_mj.config import Scenario
from fwa_mj.registry import controller_component, plant_component
from fwa_mj.schema import ConfigError, Issue

__all__ = ["CodeRef", "scenario_code", "require_code_allowed", "inspect_code", "ALLOW_FLAG",
           "NO_LIMITS_FLAG", "NO_LIMITS_ENV", "history_bytes", "default_memory_limit",
           "check_memory", "check_count", "check_workers", "study_scenarios", "MAX_SEEDS",
           "MAX_SWEEP_SAMPLES"]

ALLOW_FLAG = "--allow-code"
NO_LIMITS_FLAG = "--no-limits"
#: set to "1" by the command line's --no-limits, for load-time checks of a component that
#: has size limits of its own to lift them too (the MuJoCo plant's model check reads it under
#: the same name: the core names no component's module)
NO_LIMITS_ENV = "FWA_MJ_NO_LIMITS"
#: caps a command line may lift with --no-limits (docs/design.md, "Hostile input")
MAX_SEEDS = 1000
MAX_SWEEP_SAMPLES = 100_000
#: numbers kept per control period: the runner's 17 (3,) histories and the attitude
#: quaternion, the derived ones (disturbance, o1, o2), a plant's own histories (the MuJoCo
#: plant's body poses, wing angles, aerodynamic wrenches: about 60), the readings; doubled for
#: the copies metrics and recording make
_NUMBERS_PER_PERIOD = 2 * (17 * 3 + 4 + 3 * 3 + 128 + 3 * 3)
_BYTES_PER_NUMBER = 8


@dataclass(frozen=True)
class CodeRef:
    """Python code a scenario makes the rig import: `key` is the scenario key naming it
    (e.g. 'controller.entry'), `code` what it names ('file.py:Class' or 'pkg.mod:Class')."""

    key: str
    code: str


def scenario_code(sc: Scenario) -> list[CodeRef]:
    """The code the scenario's own plant and controller would import (empty: none)."""
    refs: list[CodeRef] = []
    for slot, comp in (("plant", plant_component(sc)), ("controller", controller_component(sc))):
        hook = comp.code
        named = hook(sc) if hook is not None else None
        if named:
            refs.append(CodeRef(f"{slot}.entry", str(named)))
    return refs


def require_code_allowed(scenarios: Iterable[Scenario], source: str, *,
                         allow_code: bool) -> None:
    """Raise ConfigError (bad input, exit 2) naming the code when any of `scenarios` names
    Python code and `allow_code` is false. `source`: the file named in the message."""
    if allow_code:
        return
    issues: list[Issue] = []
    for sc in scenarios:
        for ref in scenario_code(sc):
            issue = Issue(ref.key, (
                f"names Python code {ref.code!r}, which fwa-mj would import and run with your "
                f"rights; a scenario file from someone else is like a script from them. Read "
                f"the code, then pass {ALLOW_FLAG} to fly it (or install it as a package that "
                f"registers a controller, and fly it by kind)"))
            if issue not in issues:
                issues.append(issue)
    if issues:
        raise ConfigError(source, issues)


def history_bytes(sc: Scenario) -> int:
    """Estimated memory of a run's time histories, bytes: periods x numbers per period (the
    runner's, the plant's and the controller's declared telemetry)."""
    n = int(round(sc.duration_s / sc.control_period_s))
    telemetry = sum(int(math.prod(c.shape)) for c in controller_component(sc).telemetry)
    return n * (_NUMBERS_PER_PERIOD + 2 * telemetry) * _BYTES_PER_NUMBER


def default_memory_limit() -> int:
    """Bytes a run's histories may take: half the machine's memory, at most 8 GB."""
    cap = 8 * 10**9
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not POSIX
        return cap
    return int(min(cap, total // 2)) if total > 0 else cap


def check_memory(scenarios: Iterable[Scenario], source: str, *, limit_bytes: int | None,
                 at_once: int = 1) -> None:
    """Raise ConfigError when a run's estimated histories (times `at_once` runs flying
    together) exceed `limit_bytes` (None: no limit)."""
    if limit_bytes is None:
        return
    for sc in scenarios:
        need = history_bytes(sc) * at_once
        if need > limit_bytes:
            times = f" x {at_once} runs at once" if at_once > 1 else ""
            raise ConfigError(source, [Issue("duration_s", (
                f"expected a run whose histories fit in memory, got {sc.duration_s:g} s at "
                f"control_period_s = {sc.control_period_s:g} s = "
                f"{round(sc.duration_s / sc.control_period_s)} periods, about "
                f"{need / 1e9:.3g} GB{times} against a limit of {limit_bytes / 1e9:.3g} GB; "
                f"shorten the run, or pass {NO_LIMITS_FLAG} to fly it anyway"))])


def check_count(value: int, cap: int, what: str, option: str) -> None:
    """Raise ConfigError naming `option` when `value` exceeds `cap`."""
    if value > cap:
        raise ConfigError(option, [Issue("", (
            f"expected at most {cap} {what}, got {value}; pass {NO_LIMITS_FLAG} to go beyond")
        )])


def check_workers(workers: int | None) -> None:
    """Local worker processes at most the machine's CPUs (more only slow every one down)."""
    cpus = os.cpu_count() or 1
    if workers is not None and workers > cpus:
        raise ConfigError("--workers", [Issue("", (
            f"expected at most {cpus} workers (the CPUs of this machine), got {workers}; "
            f"pass {NO_LIMITS_FLAG} to start more"))])


def study_scenarios(study: Any) -> list[Scenario]:
    """The scenarios a sweep (:class:`fwa_mj.sweep.Study`) can fly, as far as their code and
    size go: the base, and the base with each grid value (a grid may switch the controller or
    its entry; random draws are numbers). A value that makes an invalid scenario is skipped:
    that sample lands as invalid without flying."""
    from fwa_mj.scenario import scenario_from_dict

    out = [study.base]
    scenario_dir = Path(study.scenario_path).resolve().parent
    for prm in study.params:
        if prm.kind != "grid" or prm.apply != "set":  # scaled values are numbers
            continue
        for value in prm.spec.values:
            try:
                out.append(scenario_from_dict(study.base_dict, str(study.path),
                                              {prm.key: value}, scenario_dir=scenario_dir))
            except ConfigError:
                continue
    return out


def inspect_code(sc: Scenario) -> list[Issue]:
    """Import the scenario's controller code without flying and build it once (as a run
    would): problems are returned as issues, never raised. Only call with the user's
    permission: importing runs the code."""
    from fwa_mj.sim import make_controller

    if not scenario_code(sc):
        return []
    try:
        make_controller(sc)
    except ValueError as exc:  # load_custom_controller's messages name the entry
        return [Issue("controller", str(exc))]
    except Exception as exc:  # the user's code raised something else while being built
        return [Issue("controller", f"building the controller raised "
                                    f"{type(exc).__name__}: {exc}")]
    return []
