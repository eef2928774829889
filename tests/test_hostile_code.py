"""Code runs only with --allow-code (issue #25 class 1; docs/design.md, "Hostile input"), for
the flights a command resolves, not for each value alone: sweeps (grid x random x base x the
sweep's overrides x --set), compare variants, --set chains, and the manifests each writes.

The oracle is differential. Each generated case runs twice, in fresh folders: with
--allow-code, the payload's marker file shows whether a resolved flight imported it; without,
the marker must never appear, and a case whose flights imported the payload must be refused
(exit 2) naming it, while a case that flew without it must fly the same unflagged. A case
refused unflagged although nothing imported the payload must name it (an input names code no
flight runs: the rule is conservative). The only code allowed unflagged is the class the
command line names itself (--entry), and only that class."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from fwa_mj.cli import main

BASE = """\
name: t
duration_s: 0.1
evaluation_start_s: 0.0
reference: {kind: step, target_m: [0, 0, 0]}
"""
CONTROLLER = """\
from pathlib import Path
import numpy as np
from fwa_mj.control.base import Command
Path(__file__).with_name("{marker}").write_text("ran")

class C:
    def __init__(self, params, ctx):
        self.w = ctx.mass_kg * ctx.gravity_mps2
    def reset(self, m):
        pass
    def update(self, t, m, r):
        return Command(F_B=np.array([0.0, 0.0, self.w]), M_B=np.zeros(3))
"""
PAYLOAD = "payload.py:C"  # named by files, grids and --set: needs --allow-code
MINE = "mine.py:C"  # named by --entry only: the user's own choice

_BASES = ["", "controller: {kind: pid}\n", "controller: {kind: ladrc_mpc}\n",
          f"controller: {{kind: custom, entry: '{PAYLOAD}'}}\n"]


def _setup(folder: Path) -> None:
    folder.mkdir()
    (folder / "payload.py").write_text(CONTROLLER.format(marker="payload.marker"))
    (folder / "mine.py").write_text(CONTROLLER.format(marker="mine.marker"))


def _sets(rng: random.Random) -> list[str]:
    pool = [["--set", "controller.kind=custom"], ["--set", "controller.kind=pid"],
            ["--set", f"controller.entry={PAYLOAD}"], ["--set", "controller.entry=null"]]
    return [a for _ in range(rng.randint(0, 3)) for a in rng.choice(pool)]


def _sweep_case(rng: random.Random, folder: Path) -> list[str]:
    (folder / "s.yaml").write_text(BASE + rng.choice(_BASES))
    params = []
    kinds = rng.choice([None, ["pid", "custom"], ["custom"], ["ladrc_mpc", "pid"]])
    if kinds:
        params.append(f"  - {{kind: grid, key: controller.kind, values: {kinds}}}")
    entries = rng.choice([None, [PAYLOAD], [PAYLOAD, "null"]])
    if entries:
        params.append(f"  - {{kind: grid, key: controller.entry, values: [{', '.join(entries)}]}}")
    if rng.random() < 0.5 or not params:
        params.append("  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}")
    text = "scenario: s.yaml\nsamples: 1\nparameters:\n" + "\n".join(params) + "\n"
    if rng.random() < 0.3:
        text += f"overrides: {{controller.kind: custom, controller.entry: '{PAYLOAD}'}}\n"
    (folder / "sw.yaml").write_text(text)
    return ["sweep", str(folder / "sw.yaml"), "--workers", "1", *_sets(rng)]


def _compare_case(rng: random.Random, folder: Path) -> list[str]:
    (folder / "s.yaml").write_text(BASE + rng.choice(_BASES))
    controllers = rng.choice(["pid", "pid,custom", "custom", "ladrc_mpc,pid"])
    return ["compare", str(folder / "s.yaml"), "--plants", "reduced", "--controllers",
            controllers, "--no-record", *_sets(rng)]


def _run_case(rng: random.Random, folder: Path) -> list[str]:
    (folder / "s.yaml").write_text(BASE + rng.choice(_BASES))
    entry = ["--entry", str(folder / MINE)] if rng.random() < 0.5 else []
    return ["run", str(folder / "s.yaml"), "--no-record", *entry, *_sets(rng)]


_CASES = {"sweep": _sweep_case, "compare": _compare_case, "run": _run_case}


def _fly(argv: list[str], folder: Path, name: str, capsys) -> tuple[int, set[str], str]:
    for marker in folder.glob("*.marker"):
        marker.unlink()
    out = folder / name
    out.mkdir()
    code = main([*argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    return code, {p.stem for p in folder.glob("*.marker")}, err


@pytest.mark.parametrize("seed", range(60))
def test_code_runs_only_with_allow_code_on_every_resolved_flight(tmp_path: Path, capsys,
                                                                 seed: int) -> None:
    rng = random.Random(seed)
    kind = ["sweep", "compare", "run"][seed % 3]
    folder = tmp_path / "case"
    _setup(folder)
    argv = _CASES[kind](rng, folder)
    code_with, ran_with, err_with = _fly([*argv, "--allow-code"], folder, "with", capsys)
    code, ran, err = _fly(argv, folder, "without", capsys)
    case = f"{argv} with: exit {code_with} ran {ran_with}; without: exit {code}\n{err}"
    assert "payload" not in ran, case
    assert ran <= ({"mine"} if "--entry" in argv else set()), case
    if "payload" in ran_with:
        assert code == 2 and "payload.py:C" in err and "--allow-code" in err, case
        assert not any((folder / "without").iterdir()), case  # refused before anything flew
    elif code_with == 0 and code != 0:
        # refused although no flight imported the payload: only because an input names it
        # (a sweep's base that its grid of kinds never flies is still a file naming code)
        assert code == 2 and "payload.py:C" in err and "--allow-code" in err, case
    elif code_with == 0:
        assert ran == ran_with, case  # the flag changes nothing else
    for manifest in sorted((folder / "with").glob("*.manifest.json")) if code_with == 0 else ():
        # every manifest a flagged command wrote flies again unflagged only without the payload
        code, ran, err = _fly(["run", "--from-manifest", str(manifest), "--no-record"], folder,
                              f"again-{manifest.name}", capsys)
        named = "payload.py:C" in json.dumps(json.loads(manifest.read_text())[
            "scenario_resolved"]["controller"])
        assert "payload" not in ran, (case, manifest.name)
        assert code == (2 if named or "mine" in ran_with else 0), (case, manifest.name, err)


def test_the_campaigns_sweep_runs_its_payload_only_with_the_flag(tmp_path: Path,
                                                                  capsys) -> None:
    # the case: a PID base, a grid of kinds and a grid of entries, each harmless alone
    folder = tmp_path / "case"
    _setup(folder)
    (folder / "s.yaml").write_text(BASE + "controller: {kind: pid}\n")
    (folder / "sw.yaml").write_text(
        "scenario: s.yaml\nsamples: 1\nparameters:\n"
        "  - {kind: grid, key: controller.kind, values: [pid, custom]}\n"
        f"  - {{kind: grid, key: controller.entry, values: ['{PAYLOAD}']}}\n")
    argv = ["sweep", str(folder / "sw.yaml"), "--workers", "1"]
    code, ran, err = _fly(argv, folder, "without", capsys)
    assert code == 2 and ran == set() and "payload.py:C" in err
    assert main(["validate", str(folder / "sw.yaml")]) == 0  # says ok, and names the code
    assert "runs Python code" in capsys.readouterr().out
    assert not (folder / "payload.marker").exists()
    code, ran, _ = _fly([*argv, "--allow-code"], folder, "with", capsys)
    assert code == 0 and ran == {"payload"}


def test_entry_consents_to_its_own_class_only(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "case"
    _setup(folder)
    (folder / "s.yaml").write_text(BASE)
    mine = ["run", str(folder / "s.yaml"), "--no-record", "--entry", str(folder / MINE)]
    code, ran, _ = _fly(mine, folder, "mine", capsys)
    assert code == 0 and ran == {"mine"}
    # a later --set replaces the class --entry named: that other code was never consented to
    code, ran, err = _fly([*mine, "--set", f"controller.entry={folder / PAYLOAD}"], folder,
                          "swapped", capsys)
    assert code == 2 and ran == set() and "payload.py:C" in err


def test_a_manifest_and_its_report_refly_code_only_with_the_flag(tmp_path: Path,
                                                                  capsys) -> None:
    folder = tmp_path / "case"
    _setup(folder)
    (folder / "s.yaml").write_text(BASE + "controller: {kind: pid}\n")
    code, ran, _ = _fly(["run", str(folder / "s.yaml"), "--no-record", "--set",
                         "controller.kind=custom", "--set", f"controller.entry={PAYLOAD}",
                         "--allow-code"], folder, "first", capsys)
    assert code == 0 and ran == {"payload"}
    manifest = folder / "first" / "t-reduced-custom.manifest.json"
    code, ran, err = _fly(["run", "--from-manifest", str(manifest), "--no-record"], folder,
                          "again", capsys)
    assert code == 2 and ran == set() and "payload.py:C" in err
    (folder / "payload.marker").unlink(missing_ok=True)
    assert main(["report", str(manifest)]) == 2
    assert "payload.py:C" in capsys.readouterr().err and not (folder / "payload.marker").exists()


def test_every_flight_checks_its_own_scenario_under_the_command_lines_policy(
        tmp_path: Path) -> None:
    # the last line of defence, where the controller is built: a path that resolved a
    # scenario without the command's check (a worker, a future export) still refuses
    from fwa_mj.scenario import ConfigError, load_scenario
    from fwa_mj.security import code_policy
    from fwa_mj.sim import simulate

    folder = tmp_path / "case"
    _setup(folder)
    (folder / "s.yaml").write_text(BASE + f"controller: {{kind: custom, entry: '{PAYLOAD}'}}\n")
    sc = load_scenario(folder / "s.yaml")
    with code_policy(allow=False), pytest.raises(ConfigError, match="payload.py:C"):
        simulate(sc)
    assert not (folder / "payload.marker").exists()
    with code_policy(allow=False, named=[str(sc.controller.entry)]):
        assert simulate(sc).n > 0
    assert (folder / "payload.marker").exists()
