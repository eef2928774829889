"""Run manifests: everything needed to fly a run again and to know what flew it.

Provenance (docs/design.md, "Hostile input"): ``file_sha256`` hashes the scenario file and
every file the run read (:func:`flown_files`), ``flown_file_sha256`` the latter alone; ``fwa-mj
run --from-manifest`` checks the manifest's version, its resolved scenario against
``scenario_sha256`` and those files against their hashes before flying, and refuses a mismatch
unless ``--ignore-hashes``. The hashes are unkeyed: they detect accidents, not attacks (whoever
edits a manifest can recompute them), so a manifest's code and size are checked as any
scenario's are.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import platform
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fwa_mj.config import Scenario
from fwa_mj.paths import repo_root
from fwa_mj.registry import controller_component, plant_component
from fwa_mj.scenario import (
    json_issues,
    read_yaml,
    scenario_from_dict,
    scenario_hash,
    scenario_to_dict,
)
from fwa_mj.schema import ConfigError, Issue

__all__ = ["build_manifest", "scenario_from_manifest", "verify_manifest", "flown_files",
           "MANIFEST_VERSION", "IGNORE_FLAG", "refly_scenario"]

MANIFEST_VERSION = 1
_DEPENDENCIES = ("numpy", "mujoco", "osqp", "rerun-sdk", "PyYAML", "numba", "scipy")


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _git(root: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(["git", "-C", str(root), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True)


def _finish(proc: subprocess.Popen[str]) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    return proc.returncode, out


def _git_commit() -> str | None:
    """HEAD's commit of the checkout the package runs from, "+dirty" with tracked changes;
    None outside a checkout. Both git commands run at once (each is a process start, some
    5 ms, before the flight)."""
    root = repo_root()
    if root is None:  # an installed wheel: the version says what flew
        return None
    procs: list[subprocess.Popen[str]] = []
    try:
        procs.append(_git(root, "rev-parse", "HEAD"))
        procs.append(_git(root, "status", "--porcelain", "--untracked-files=no"))
        (code, head), (_, dirty) = (_finish(p) for p in procs)
    except (OSError, subprocess.SubprocessError):
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        return None
    if code != 0:
        return None
    return head.strip() + ("+dirty" if dirty.strip() else "")


def _header_version(dist: importlib.metadata.Distribution) -> str | None:
    """The ``Version`` header of a distribution's metadata, read off its header lines (the
    stdlib parses the whole file, long description included, with the email parser: some
    1.5 ms a distribution); None where the headers are not plain single lines, for the
    stdlib to read."""
    text = dist.read_text("METADATA") or dist.read_text("PKG-INFO") or dist.read_text("")
    if not text or "\r" in text:
        return None
    lines = text.split("\n")
    for i, line in enumerate(lines):
        if not line or line[0] in " \t":
            return None  # the end of the headers first, or a folded header
        name, colon, value = line.partition(":")
        if colon and name.lower() == "version":
            if i + 1 < len(lines) and lines[i + 1][:1] in (" ", "\t"):
                return None  # folded over lines
            return value.lstrip(" \t")
    return None


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in ("fwa-mj", *_DEPENDENCIES):
        try:
            dist = importlib.metadata.distribution(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
            continue
        version = _header_version(dist)
        out[name] = version if version is not None else dist.version
    return out


def flown_files(sc: Scenario) -> list[Path]:
    """The files a run of `sc` reads besides its scenario: its plant's and its controller's
    (``input_files`` hooks: the MJCF and its assets, a custom controller's .py file)."""
    out: list[Path] = []
    for comp in (plant_component(sc), controller_component(sc)):
        hook = comp.input_files
        for path in hook(sc) if hook is not None else ():
            if Path(path) not in out:
                out.append(Path(path))
    return out


def build_manifest(sc: Scenario, scenario_path: Path | None) -> dict[str, Any]:
    """The manifest dict of a run of `sc` loaded from `scenario_path`.

    Raises ConfigError, before anything flies, for a scenario strict JSON cannot hold (the
    loader refuses such values; a scenario built in Python may still carry them)."""
    files: dict[str, str | None] = {}
    if scenario_path is not None:
        files[str(scenario_path)] = _sha256(Path(scenario_path))
    flown: dict[str, str | None] = {str(p): _sha256(p) for p in flown_files(sc)}
    files.update(flown)
    resolved = scenario_to_dict(sc)
    problems = json_issues(resolved)
    if problems:
        raise ConfigError(sc.name, problems)
    return {
        "manifest_version": MANIFEST_VERSION,
        "scenario_resolved": resolved,
        "scenario_sha256": scenario_hash(sc),
        "file_sha256": files,
        "flown_file_sha256": flown,
        "seed": sc.seed,
        "versions": _versions(),
        "git_commit": _git_commit(),
        "platform": {"system": platform.system(), "release": platform.release(),
                     "machine": platform.machine(), "python_implementation":
                     platform.python_implementation()},
        "command": [str(a) for a in sys.argv],
    }


def scenario_from_manifest(path: Path, *, verify: bool = False) -> Scenario:
    """The resolved scenario of a manifest, validated again like any scenario.

    verify: also refuse (ConfigError, every problem listed) a manifest of another version, a
    resolved scenario that no longer matches its recorded hash (hand-edited), and a file the
    run would read whose contents differ from the ones flown (:func:`verify_manifest`)."""
    data = read_yaml(path)  # JSON is YAML; the strict reader also guards size and aliases
    resolved = data.get("scenario_resolved") if isinstance(data, dict) else None
    if not isinstance(resolved, dict):
        raise ConfigError(str(path), [Issue("scenario_resolved",
                                            "expected the resolved scenario mapping of a "
                                            "fwa-mj manifest, got nothing")])
    if verify and data.get("manifest_version") != MANIFEST_VERSION:
        raise ConfigError(str(path), [Issue("manifest_version", (
            f"expected {MANIFEST_VERSION} (this fwa-mj's manifests), got "
            f"{data.get('manifest_version')!r}; pass {IGNORE_FLAG} to fly it anyway"))])
    sc = scenario_from_dict(resolved, str(path))
    if verify:
        problems = verify_manifest(data, sc)
        if problems:
            raise ConfigError(str(path), problems)
    return sc


IGNORE_FLAG = "--ignore-hashes"


def refly_scenario(path: Path, *, allow_code: bool, verify: bool = True,
                   limits: bool = True) -> Scenario:
    """The scenario of manifest `path` for a command that flies it again (report, an export):
    the same checks ``run --from-manifest`` makes, so that no path forgets one. The version,
    scenario hash and files' hashes unless not `verify` (--ignore-hashes); Python code only
    with `allow_code`; the histories within the memory limit unless not `limits`
    (--no-limits). ConfigError (exit 2) names each problem, before anything flies."""
    from fwa_mj.security import check_memory, default_memory_limit, require_code_allowed

    sc = scenario_from_manifest(path, verify=verify)
    require_code_allowed([sc], str(path), allow_code=allow_code)
    check_memory([sc], str(path), limit_bytes=default_memory_limit() if limits else None)
    return sc


def verify_manifest(data: Mapping[str, Any], sc: Scenario) -> list[Issue]:
    """What of the manifest `data` no longer matches: the resolved scenario's hash, and the
    sha256 of every file a run of `sc` reads against the one recorded when it flew."""
    issues: list[Issue] = []
    told = f"; pass {IGNORE_FLAG} to fly it anyway"
    if data.get("scenario_sha256") != scenario_hash(sc):
        issues.append(Issue("scenario_resolved", (
            f"its sha256 {scenario_hash(sc)[:12]}... differs from the recorded "
            f"scenario_sha256 {str(data.get('scenario_sha256'))[:12]}...: the manifest was "
            f"edited{told}")))
    recorded = data.get("flown_file_sha256", data.get("file_sha256"))
    if not isinstance(recorded, Mapping):
        recorded = {}
    for path in flown_files(sc):
        want, have = recorded.get(str(path)), _sha256(path)
        if want is None:
            issues.append(Issue("file_sha256", f"{str(path)!r} is read by the run but has no "
                                               f"recorded hash{told}"))
        elif have is None:
            issues.append(Issue("file_sha256", f"{str(path)!r} cannot be read (it flew with "
                                               f"sha256 {want[:12]}...){told}"))
        elif have != want:
            issues.append(Issue("file_sha256", (
                f"{str(path)!r} has changed since the run: sha256 {have[:12]}... against "
                f"{want[:12]}... recorded{told}")))
    return issues
