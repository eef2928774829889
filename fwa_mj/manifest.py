"""Run manifests: everything needed to fly a run again and to know what flew it."""

from __future__ import annotations

import hashlib
import importlib.metadata
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from fwa_mj.config import Scenario
from fwa_mj.paths import repo_root
from fwa_mj.registry import plant_component
from fwa_mj.scenario import read_yaml, scenario_from_dict, scenario_hash, scenario_to_dict

__all__ = ["build_manifest", "scenario_from_manifest", "MANIFEST_VERSION"]

MANIFEST_VERSION = 1
_DEPENDENCIES = ("numpy", "mujoco", "osqp", "rerun-sdk", "PyYAML", "numba", "scipy")


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _git_commit() -> str | None:
    root = repo_root()
    if root is None:  # an installed wheel: the version says what flew
        return None
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                            "--untracked-files=no"], capture_output=True, text=True, timeout=5,
                           check=False)
    return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for dist in ("fwa-mj", *_DEPENDENCIES):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def build_manifest(sc: Scenario, scenario_path: Path | None) -> dict[str, Any]:
    """The manifest dict of a run of `sc` loaded from `scenario_path`."""
    files: dict[str, str | None] = {}
    if scenario_path is not None:
        files[str(scenario_path)] = _sha256(Path(scenario_path))
    inputs = plant_component(sc).input_files
    for path in inputs(sc) if inputs is not None else ():
        files[str(path)] = _sha256(path)
    return {
        "manifest_version": MANIFEST_VERSION,
        "scenario_resolved": scenario_to_dict(sc),
        "scenario_sha256": scenario_hash(sc),
        "file_sha256": files,
        "seed": sc.seed,
        "versions": _versions(),
        "git_commit": _git_commit(),
        "platform": {"system": platform.system(), "release": platform.release(),
                     "machine": platform.machine(), "python_implementation":
                     platform.python_implementation()},
        "command": sys.argv,
    }


def scenario_from_manifest(path: Path) -> Scenario:
    """The resolved scenario of a manifest, validated again like any scenario."""
    data = read_yaml(path)  # JSON is YAML; the strict reader also guards size and aliases
    resolved = data.get("scenario_resolved") if isinstance(data, dict) else None
    if not isinstance(resolved, dict):
        from fwa_mj.schema import ConfigError, Issue

        raise ConfigError(str(path), [Issue("scenario_resolved",
                                            "expected the resolved scenario mapping of a "
                                            "fwa-mj manifest, got nothing")])
    return scenario_from_dict(resolved, str(path))
