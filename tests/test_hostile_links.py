"""Planted links and look-alike names (issue #25 class 3; docs/design.md, "Outputs"): no
command writes through a link, follows one out of its folder, or deletes what it did not
write. Each case plants the thing for real and checks the victim afterwards."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from fwa_mj.cli import main

BASE = """\
name: t
duration_s: 0.2
evaluation_start_s: 0.0
reference: {kind: step, target_m: [0, 0, 0]}
"""
STEM = "t-reduced-ladrc_mpc"
ROOT_USER = hasattr(os, "geteuid") and os.geteuid() == 0


def _scenario(tmp_path: Path) -> Path:
    f = tmp_path / "s.yaml"
    f.write_text(BASE)
    return f


def _victim(tmp_path: Path) -> Path:
    """A folder outside every output folder, with a file whose contents must survive."""
    v = tmp_path / "victim"
    v.mkdir()
    (v / "precious.txt").write_text("keep me")
    return v


def _intact(victim: Path) -> bool:
    return sorted(p.name for p in victim.iterdir()) == ["precious.txt"] and \
        (victim / "precious.txt").read_text() == "keep me"


def _run(scenario: Path, out: Path | None, *extra: str) -> int:
    args = ["run", str(scenario), "--no-record", "--quiet", *extra]
    return main(args + (["--out", str(out)] if out is not None else []))


def test_a_link_planted_as_the_lock_file_is_refused_and_its_target_untouched(
        tmp_path: Path, capsys) -> None:
    victim = _victim(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / ".fwa-mj.lock").symlink_to(victim / "precious.txt")
    assert _run(_scenario(tmp_path), out) == 2
    err = capsys.readouterr().err
    assert ".fwa-mj.lock" in err and "symbolic link" in err
    assert _intact(victim) and (out / ".fwa-mj.lock").is_symlink()


def test_a_planted_stage_link_never_moves_results_out_of_the_folder(tmp_path: Path,
                                                                    capsys) -> None:
    scenario = _scenario(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    assert _run(scenario, out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    victim = _victim(tmp_path)
    # a "commit cut short" the next writer would finish: it names this run's files
    (victim / "committing.json").write_text(json.dumps({"names": sorted(before),
                                                        "written": []}))
    (out / ".fwa-mj-stage-abcdefgh").symlink_to(victim)
    assert _run(scenario, out, "--force") == 0
    after = {p.name: p.read_bytes() for p in out.iterdir() if not p.is_symlink()}
    assert sorted(after) == sorted(before)  # the new set, in its place
    assert sorted(p.name for p in victim.iterdir()) == ["committing.json", "precious.txt"]
    assert (victim / "precious.txt").read_text() == "keep me"


def test_force_replaces_only_regular_files_the_rig_wrote(tmp_path: Path, capsys) -> None:
    scenario = _scenario(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    folder = out / f"{STEM}.metrics.json"  # a folder named like a result
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    assert _run(scenario, out, "--force") == 2
    err = capsys.readouterr().err
    assert "a folder where fwa-mj would write a result" in err
    assert (folder / "notes.txt").read_text() == "mine"
    folder.joinpath("notes.txt").unlink()
    folder.rmdir()
    victim = _victim(tmp_path)
    link = out / f"{STEM}.manifest.json"
    link.symlink_to(victim / "precious.txt")
    assert _run(scenario, out, "--force") == 2
    assert _refused_link(capsys.readouterr().err)
    assert link.is_symlink() and _intact(victim)
    link.unlink()
    link.symlink_to(tmp_path / "nowhere")  # dangling: still there, still not the rig's
    assert _run(scenario, out) == 2
    assert link.is_symlink() and _refused_link(capsys.readouterr().err)
    link.unlink()
    link.symlink_to(out / "elsewhere.json")  # pointing inside the folder: not the rig's either
    assert _run(scenario, out, "--force") == 2
    assert link.is_symlink() and "a symbolic link" in capsys.readouterr().err


def _refused_link(err: str) -> bool:
    return "a symbolic link" in err or "leaves the output folder" in err


def _old(path: Path) -> None:
    past = time.time() - 3600
    os.utime(path, (past, past), follow_symlinks=False)


def test_the_next_run_removes_only_stages_it_made(tmp_path: Path, monkeypatch,
                                                  capsys) -> None:
    monkeypatch.chdir(tmp_path)
    runs = tmp_path / "runs"
    runs.mkdir()
    victim = _victim(tmp_path)
    link = runs / ".stage-t-reduced-ladrc_mpc-20200101T000000Z-abcdef"
    link.symlink_to(victim)
    _old(link)
    lookalike = runs / ".stage-mine"  # not a stage's name: someone's own folder
    lookalike.mkdir()
    (lookalike / "data.txt").write_text("mine")
    _old(lookalike)
    planted = None
    if ROOT_USER:  # a real stage-named folder another user made
        planted = runs / ".stage-t-reduced-ladrc_mpc-20200101T000001Z-abcdef"
        planted.mkdir()
        (planted / "theirs.txt").write_text("theirs")
        os.chown(planted, 65534, 65534)
        _old(planted)
    killed = runs / ".stage-t-reduced-ladrc_mpc-20200101T000002Z-abcdef"  # ours, owner dead
    killed.mkdir()
    _old(killed)
    assert _run(_scenario(tmp_path), None) == 0
    assert "removed" in capsys.readouterr().err and not killed.exists()
    assert link.is_symlink() and _intact(victim)
    assert (lookalike / "data.txt").read_text() == "mine"
    if planted is not None:
        assert (planted / "theirs.txt").read_text() == "theirs"


def _sweep(tmp_path: Path) -> Path:
    _scenario(tmp_path)
    sweep = tmp_path / "study.yaml"
    sweep.write_text("scenario: s.yaml\nsamples: 2\nparameters:\n"
                     "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n")
    return sweep


def test_sweep_resume_never_follows_a_planted_folder_or_journal(tmp_path: Path, monkeypatch,
                                                               capsys) -> None:
    monkeypatch.chdir(tmp_path)
    sweep = _sweep(tmp_path)
    (tmp_path / "runs").mkdir()
    victim = _victim(tmp_path)
    (tmp_path / "runs" / "study-sweep-29991231T235959.000000Z-abcdef").symlink_to(victim)
    assert main(["sweep", str(sweep), "--resume", "--workers", "1", "--quiet"]) == 2
    assert "no folder of sweep study to resume" in capsys.readouterr().err
    assert _intact(victim)
    out = tmp_path / "out"
    out.mkdir()
    journal = out / "study.rows.jsonl"
    journal.symlink_to(victim / "precious.txt")
    assert main(["sweep", str(sweep), "--out", str(out), "--resume", "--workers", "1",
                 "--quiet"]) == 2
    assert _refused_link(capsys.readouterr().err) and _intact(victim)
    journal.unlink()
    os.mkfifo(journal)  # a FIFO would block the reader forever
    assert main(["sweep", str(sweep), "--out", str(out), "--resume", "--workers", "1",
                 "--quiet"]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_compare_refuses_a_folder_or_link_in_a_result_place(tmp_path: Path, capsys) -> None:
    scenario = _scenario(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    table = out / "t.compare.json"
    table.mkdir()
    (table / "notes.txt").write_text("mine")
    args = ["compare", str(scenario), "--plants", "reduced", "--controllers", "pid",
            "--out", str(out), "--no-record", "--quiet", "--force"]
    assert main(args) == 2
    assert "a folder where fwa-mj would write a result" in capsys.readouterr().err
    assert (table / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in out.iterdir()) == ["t.compare.json"]  # nothing flew
    (table / "notes.txt").unlink()
    table.rmdir()
    victim = _victim(tmp_path)
    (out / "t-reduced-pid.metrics.json").symlink_to(victim / "precious.txt")
    assert main(args) == 2
    assert _refused_link(capsys.readouterr().err) and _intact(victim)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="FIFOs")
def test_a_fifo_planted_as_the_lock_file_neither_blocks_nor_is_written(tmp_path: Path,
                                                                       capsys) -> None:
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / ".fwa-mj.lock")
    assert _run(_scenario(tmp_path), out) == 2
    assert "not a regular file" in capsys.readouterr().err
