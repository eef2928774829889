"""Flatten and compare metrics dicts: the one implementation shared by
tests/test_golden_metrics.py and tools/golden_metrics.py.

The golden cases compare within stated tolerances, never by bits (#24 item 2; docs/testing.md,
"The golden table across machines"). A closed loop carries the last bits of what it calls
beyond the rig's source (libm, numpy's SIMD loops, MuJoCo, and the order of the rig's own sums)
on, and how far depends on the flight, so a case's tolerance is what was measured between two
platforms for it (:func:`case_tolerance`):

- a case recorded as not platform-sensitive: floats within :data:`CROSS_PLATFORM_RTOL`
  relative (absolute 1e-12 near zero), which it held between two CPUs with margin;
- a platform-sensitive case whose floats moved by at most :data:`BOUNDED_SPREAD` relative:
  within :data:`SPREAD_FACTOR` times its measured spread, and the other leaves that moved then
  (the MPC's iteration maximum, which moves by whole termination checks) compared by type only;
- a case that moved by more (the flapping mode's mostly saturated loop, which moved by a few
  per cent to a factor of three): no bound holds across CPUs, so it is compared within
  :data:`CROSS_PLATFORM_RTOL` on the table's own platform (:func:`platform_fingerprint`), where
  only a change of the rig's arithmetic can move it, and left out elsewhere.

Ints, strings, None, NaN and the key set always compare exactly (bar the moved leaves above).
Nested dicts become "a.b" paths and lists "a[0]" paths; an empty dict or list is a leaf of its
own, so a section that empties out shows as a difference. :func:`compare` without a tolerance
is the exact comparison (float bits: 0.1 + 0.2 is not 0.3, -0.0 is not 0.0, NaN equals NaN).
"""

from __future__ import annotations

import importlib.metadata
import math
import platform
from pathlib import Path
from typing import Any

__all__ = ["flatten", "compare", "same", "strip", "case_keys", "fly_case", "PLANTS",
           "platform_fingerprint", "compare_across_platforms", "spread", "CROSS_PLATFORM_RTOL",
           "case_tolerance", "compare_case", "SPREAD_FACTOR", "BOUNDED_SPREAD"]

PLANTS = ("reduced", "mujoco")


def flatten(metrics: Any, prefix: str = "") -> dict[str, Any]:
    """{key path: leaf value} of a nested dict/list."""
    out: dict[str, Any] = {}
    if isinstance(metrics, dict) and metrics:
        for k, v in metrics.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(metrics, (list, tuple)) and metrics:
        for i, v in enumerate(metrics):
            out.update(flatten(v, f"{prefix}[{i}]"))
    else:
        out[prefix] = list(metrics) if isinstance(metrics, tuple) else metrics
    return out


def same(a: Any, b: Any) -> bool:
    """Exact equality of two leaves (see the module docstring)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a.hex() == b.hex() or (math.isnan(a) and math.isnan(b))
    return bool(a == b)


def compare(expected: Any, actual: Any, rtol: float | None = None,
            loose: tuple[str, ...] = ()) -> list[str]:
    """One line per key path where `actual` differs from `expected` (empty: identical);
    with rtol, floats equal within it (:func:`compare_across_platforms`); the paths in
    `loose` compared by type only."""
    e, a = flatten(expected), flatten(actual)
    diffs = []
    for path in sorted(e.keys() | a.keys()):
        if path not in a:
            diffs.append(f"{path}: missing (expected {e[path]!r})")
        elif path not in e:
            diffs.append(f"{path}: unexpected {a[path]!r}")
        elif path in loose:
            if type(e[path]) is not type(a[path]):
                diffs.append(f"{path}: expected a {type(e[path]).__name__}, got {a[path]!r}")
        elif not (same(e[path], a[path]) if rtol is None else _close(e[path], a[path], rtol)):
            diffs.append(f"{path}: expected {e[path]!r}, got {a[path]!r}")
    return diffs


#: relative tolerance of a float off the table's platform (absolute below 1e-12); a case whose
#: metrics moved by more between two platforms is platform-sensitive (:func:`spread`)
CROSS_PLATFORM_RTOL = 1e-5
_ATOL = 1e-12
#: a platform-sensitive case may move by this many times its measured spread: the spread is
#: one pair of platforms' (a third may differ more), and a reordered sum of the rig's own moves
#: a case by the same kind of amount
SPREAD_FACTOR = 4.0
#: the largest measured spread a case is given a bound for across platforms; the wrench mode's
#: sensitive cases moved by at most 1.1e-2, the flapping mode's by 1.9 to 35
BOUNDED_SPREAD = 0.05
#: the packages whose numerical code a flight runs
_PACKAGES = ("numpy", "scipy", "mujoco", "numba", "llvmlite", "osqp", "daqp")


def platform_fingerprint() -> dict[str, Any]:
    """What the flown numbers depend on beyond the source: the machine, the CPU model, the
    CPU numba compiles for, numpy's SIMD dispatch targets, Python and package versions."""
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        cpu = platform.processor()
    out: dict[str, Any] = {"machine": platform.machine(), "cpu": cpu,
                           "python": ".".join(platform.python_version_tuple()[:2])}
    try:
        import llvmlite.binding as llvm

        out["llvm_host_cpu"] = llvm.get_host_cpu_name()
    except Exception:  # noqa: BLE001 - no numba: nothing is compiled for the CPU
        out["llvm_host_cpu"] = None
    try:
        from numpy._core import _multiarray_umath as umath

        found = umath.__cpu_features__
        out["numpy_simd"] = [t for t in [*umath.__cpu_baseline__, *umath.__cpu_dispatch__]
                             if found.get(t)]
    except (ImportError, AttributeError):
        out["numpy_simd"] = None
    for name in _PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def _close(e: Any, a: Any, rtol: float) -> bool:
    if isinstance(e, float) and isinstance(a, float):
        if math.isnan(e) or math.isnan(a):
            return math.isnan(e) and math.isnan(a)
        return abs(a - e) <= max(rtol * abs(e), _ATOL)
    return same(e, a)


def compare_across_platforms(expected: Any, actual: Any,
                             rtol: float = CROSS_PLATFORM_RTOL) -> list[str]:
    """:func:`compare` with floats equal within rtol (absolute 1e-12 near zero); ints,
    strings, None and the key set still compare exactly."""
    return compare(expected, actual, rtol)


def case_tolerance(table: dict[str, Any], key: str,
                   same_platform: bool) -> tuple[float | None, tuple[str, ...], str]:
    """(rtol, loose paths, why) for the case `key` of the golden table (module doc); rtol
    None: the case is not compared here, for the reason given."""
    moved = table.get("platform_sensitive", {}).get(key)
    if moved is None:
        return CROSS_PLATFORM_RTOL, (), "not platform-sensitive"
    worst = float(moved["max_relative"])
    if worst <= BOUNDED_SPREAD:
        return (max(CROSS_PLATFORM_RTOL, SPREAD_FACTOR * worst), tuple(moved["other"]),
                f"platform-sensitive, spread {worst:g}")
    if same_platform:
        return CROSS_PLATFORM_RTOL, (), f"platform-sensitive beyond a bound (spread {worst:g}), " \
            "on the table's platform"
    return None, (), (f"platform-sensitive beyond a bound (between two platforms its floats "
                      f"moved by up to {worst:g} relative, other leaves: "
                      f"{', '.join(moved['other']) or 'none'}): compared on the table's "
                      f"platform only")


def compare_case(table: dict[str, Any], key: str, actual: Any,
                 same_platform: bool) -> tuple[list[str] | None, str]:
    """(differences, why that tolerance) of case `key`'s metrics `actual` against the table;
    differences None: the case is not compared on this platform."""
    rtol, loose, why = case_tolerance(table, key, same_platform)
    if rtol is None:
        return None, why
    return compare(table["cases"][key], actual, rtol, loose), f"within {rtol:g} relative ({why})"


def spread(one: Any, other: Any) -> tuple[float, list[str]]:
    """How far two metrics dicts of a case are apart: the largest relative difference of a
    float leaf (differences below 1e-12 absolute left out; inf where one is zero), and the
    paths of the other leaves that differ (ints, strings, NaN against a number, a key in one
    only)."""
    e, a = flatten(one), flatten(other)
    worst, other_paths = 0.0, []
    for path in sorted(e.keys() | a.keys()):
        if path not in e or path not in a:
            other_paths.append(path)
            continue
        x, y = e[path], a[path]
        if isinstance(x, float) and isinstance(y, float) and not (math.isnan(x)
                                                                  or math.isnan(y)):
            d = abs(x - y)
            if d > _ATOL:
                worst = max(worst, d / abs(x) if x != 0.0 else math.inf)
        elif not same(x, y):
            other_paths.append(path)
    return worst, other_paths


def strip(metrics: dict[str, Any], excluded: list[str]) -> dict[str, Any]:
    """A copy of `metrics` without the dotted key paths in `excluded` (a path whose parent is
    missing or null is skipped)."""
    out = _copy(metrics)
    for path in excluded:
        *parents, last = path.split(".")
        node: Any = out
        for k in parents:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return out


def _copy(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _copy(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_copy(v) for v in x]
    return x


#: flapping scenarios also flown by the article's LADRC-MPC (case key "<path>|mujoco|ladrc_mpc")
LADRC_ON_FLAPPING = ("flapping_cruise", "flapping_turn", "flapping_slow")


def case_keys(root: Path) -> list[str]:
    """The case keys, "<scenario path relative to root>|<plant>", of every shipped scenario
    (scenarios/*.yaml and scenarios/faults/*.yaml, not the sweeps) on every plant that can take
    its controller's output (the ornithopter autopilot's actuator commands fly the MuJoCo
    plant's flapping mode only: the loader refuses it elsewhere, tests/test_command_path.py)."""
    from fwa_mj import ConfigError, load_scenario
    from fwa_mj.scenario import OutputMismatch

    paths = sorted((root / "scenarios").glob("*.yaml")) + sorted(
        (root / "scenarios" / "faults").glob("*.yaml"))
    keys = []
    for p in paths:
        for plant in PLANTS:
            try:
                load_scenario(p, {"plant.kind": plant})
            except ConfigError as exc:
                if exc.issues and all(isinstance(i, OutputMismatch) for i in exc.issues):
                    continue
                raise
            keys.append(f"{p.relative_to(root).as_posix()}|{plant}")
    # the article's LADRC-MPC on the flapping scenarios the autopilot flies by default (their
    # files keep its settings): the rows README compares the autopilot with
    keys += [f"scenarios/{name}.yaml|mujoco|ladrc_mpc" for name in LADRC_ON_FLAPPING]
    return keys


def fly_case(root: Path, key: str) -> dict[str, Any]:
    """The full metrics dict of one case, through the public API only."""
    from fwa_mj import compute_metrics, load_scenario, simulate

    rel, plant, *controller = key.split("|")
    sc = load_scenario(root / rel, {"plant.kind": plant,
                                    **({"controller.kind": controller[0]} if controller else {})})
    return compute_metrics(simulate(sc))
