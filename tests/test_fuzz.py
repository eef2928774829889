"""Fuzz (issue #14, "What must be true"): a few hundred mutated scenario files through
`validate` and, where they validate, a short `run`: no traceback (main always returns), no hang
(each case under an alarm), every exit code in {0, 2, 3}. Seeded, so a failure reproduces:
the failing case's file is kept in the message."""

from __future__ import annotations

import copy
import math
import random
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from fwa_mj.cli import main
from fwa_mj.scenario import read_yaml

ROOT = Path(__file__).resolve().parent.parent
BASES = ["paper_spiral_disturbed", "paper_altitude_step", "paper_spiral_noise",
         "faults/dropout_missing", "faults/outliers", "faults/model_mismatch",
         "faults/actuator_delay", "mujoco_hover"]
CASES = 300
SEED = 1414
CASE_TIMEOUT_S = 30  # generous: 2 shared cores; a hang is minutes, not seconds
RUN_PERIODS = 5      # a short run: the fuzz looks for crashes, not for flight quality
EXTREMES: list[Any] = [1e308, -1e308, 0, -0.0, 1e-308, 10**30, -1, 2**63, math.nan, math.inf,
                       -math.inf, 1e-12, 4294967296]
SWAPS: list[Any] = ["text", "", [], {}, None, True, [1, 2], {"a": 1}, [[0, 0, 0]], "1e3",
                    "١٢", "2024-01-01"]
KEYS = ["kind", "controler", "zz", "params", "entry", "model", "name"]


class _Hang(BaseException):
    """Raised by the alarm: not an Exception, so only this test catches it."""


def _leaves(node: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(node, dict):
        for k, v in node.items():
            yield path + (k,)
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield path + (i,)
            yield from _leaves(v, path + (i,))


def _parent(doc: Any, path: tuple[Any, ...]) -> Any:
    for k in path[:-1]:
        doc = doc[k]
    return doc


def _mutate(rng: random.Random, doc: dict[str, Any]) -> str:
    """One to three structural mutations, then maybe a few random bytes: the file's text."""
    doc = copy.deepcopy(doc)
    for _ in range(rng.choice((1, 1, 2, 3))):
        paths = list(_leaves(doc))
        if not paths:
            break
        path = rng.choice(paths)
        parent, key = _parent(doc, path), path[-1]
        op = rng.random()
        if op < 0.25:
            del parent[key]
        elif op < 0.55:
            parent[key] = rng.choice(SWAPS)
        elif op < 0.85:
            parent[key] = rng.choice(EXTREMES)
        elif isinstance(parent[key], dict):
            parent[key][rng.choice(KEYS)] = rng.choice(SWAPS + EXTREMES)
        else:
            parent[key] = {"kind": rng.choice(["custom", "helix", "sinusoid", "x"])}
    text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
    if rng.random() < 0.15:
        raw = bytearray(text.encode())
        for _ in range(rng.randint(1, 8)):
            raw.insert(rng.randrange(len(raw) + 1), rng.randrange(256))
        text = raw.decode("utf-8", errors="surrogateescape")
    return text


def _short(path: Path) -> bool:
    """Rewrite a valid file to fly RUN_PERIODS periods from t = 0 (False: not a mapping)."""
    data = read_yaml(path)
    period = data.get("control_period_s", 0.01)
    if not isinstance(period, (int, float)) or isinstance(period, bool):
        period = 0.01
    data = dict(data)
    data["duration_s"] = RUN_PERIODS * float(period)
    data["evaluation_start_s"] = 0.0
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    return True


@pytest.fixture
def alarm() -> Iterator[None]:
    def ring(signum: int, frame: Any) -> None:
        raise _Hang

    old = signal.signal(signal.SIGALRM, ring)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, old)


def _call(argv: list[str]) -> int | str:
    """main(argv) under the alarm: its exit code, or what went wrong."""
    signal.setitimer(signal.ITIMER_REAL, CASE_TIMEOUT_S)
    try:
        return main(argv)
    except _Hang:
        return f"hang: over {CASE_TIMEOUT_S} s"
    except SystemExit as exc:  # argparse: a CLI argument problem (none are fuzzed)
        return f"SystemExit({exc.code})"
    except BaseException as exc:  # noqa: B036 - an escaped exception is a traceback
        return f"traceback: {type(exc).__name__}: {exc}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)


def _fuzz(tmp_path: Path, capsys: Any, bases: list[str], cases: int, seed: int,
          record: bool) -> tuple[list[str], dict[int, int], int]:
    """`cases` mutated files of `bases` (in turn) through validate and, where they validate,
    a short run (recording written when `record`): (failures, exit-code counts, flown)."""
    rng = random.Random(seed)
    docs = {name: dict(read_yaml(ROOT / "scenarios" / f"{name}.yaml")) for name in bases}
    out = tmp_path / "out"
    out.mkdir()
    failures: list[str] = []
    flown = 0
    codes: dict[int, int] = {}
    for i in range(cases):
        name = bases[i % len(bases)]
        f = tmp_path / f"case{i:03d}.yaml"
        text = _mutate(rng, docs[name])
        f.write_bytes(text.encode("utf-8", errors="surrogateescape"))
        code = _call(["validate", str(f)])
        if code == 0:
            _short(f)
            code = _call(["run", str(f), "--out", str(out), "--quiet", "--force",
                          *(() if record else ("--no-record",))])
            flown += 1
        capsys.readouterr()
        if not isinstance(code, int) or code not in (0, 2, 3):
            failures.append(f"case {i} ({name}): {code}\n{text[:2000]}")
        else:
            codes[code] = codes.get(code, 0) + 1
    return failures, codes, flown


def test_mutated_scenarios_never_crash_or_hang(tmp_path: Path, capsys, alarm) -> None:
    failures, codes, flown = _fuzz(tmp_path, capsys, BASES, CASES, SEED, record=False)
    assert not failures, "\n\n".join(failures[:5])
    # the fuzz must reach both the loader's refusals and real flights
    assert codes.get(2, 0) > CASES // 4 and flown > CASES // 10, (codes, flown)


#: the scenarios whose recordings draw the most optional histories (wind, turbulence, IMU,
#: position fixes, the estimate): the recorded fuzz's bases
RECORDED_BASES = ["paper_spiral_turbulence", "paper_spiral_imu_mocap", "outdoor_gnss",
                  "mujoco_hover_imu"]
RECORDED_CASES = 32


def test_mutated_scenarios_with_their_recordings_never_crash(tmp_path: Path, capsys,
                                                              alarm) -> None:
    """The same fuzz with the recording written (the test above flies --no-record): a run
    cut short by an extreme value must still draw every history it keeps. A 1e6 m/s wind
    stopping a reduced run in its first period once left its wind history a row short, and
    the recorder raised (tests/test_hostile.py has that case itself)."""
    failures, codes, _ = _fuzz(tmp_path, capsys, RECORDED_BASES, RECORDED_CASES, SEED + 1,
                               record=True)
    assert not failures, "\n\n".join(failures[:5])
    recorded = codes.get(0, 0) + codes.get(3, 0)
    assert recorded >= 3 and len(list((tmp_path / "out").glob("*.rrd"))) >= 1, codes
