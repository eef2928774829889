"""Every path that flies a manifest again applies run --from-manifest's checks (issue #25
class 5: `report` applied neither the memory cap nor the hash check, so an edited
`duration_s: 1e6` took 24 GB), and the checksums' limit said plainly (class 8: they are unkeyed,
so they detect accidents, not attacks; the docs must not promise more)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import fwa_mj.security
from fwa_mj.cli import main
from fwa_mj.scenario import scenario_from_dict, scenario_hash

ROOT = Path(__file__).resolve().parent.parent
YAML = """\
name: t
duration_s: 0.2
evaluation_start_s: 0.0
reference: {kind: step, target_m: [0, 0, 1]}
"""
STEM = "t-reduced-pid"


@pytest.fixture()
def flown(tmp_path: Path) -> Path:
    """A run's folder (manifest and metrics, no recording), flown with the PID controller."""
    pytest.importorskip("matplotlib")
    f = tmp_path / "s.yaml"
    f.write_text(YAML + "controller: {kind: pid}\n")
    out = tmp_path / "run"
    out.mkdir()
    assert main(["run", str(f), "--out", str(out), "--quiet", "--no-record"]) == 0
    return out


def _edit(folder: Path, key: str, value: object, *, rehash: bool) -> Path:
    """A copy of the run's manifest with scenario_resolved[key] = value (its metrics beside
    it), the scenario hash recomputed as anyone can when `rehash`."""
    data = json.loads((folder / f"{STEM}.manifest.json").read_text())
    data["scenario_resolved"][key] = value
    if rehash:
        data["scenario_sha256"] = scenario_hash(scenario_from_dict(data["scenario_resolved"]))
    edited = folder.parent / f"edited-{key}-{value}-{rehash}"
    edited.mkdir()
    (edited / f"{STEM}.manifest.json").write_text(json.dumps(data))
    (edited / f"{STEM}.metrics.json").write_bytes((folder / f"{STEM}.metrics.json").read_bytes())
    return edited / f"{STEM}.manifest.json"


def _report_files(manifest: Path) -> list[str]:
    return sorted(p.name for p in manifest.parent.glob("*report*"))


def test_report_checks_the_manifests_hashes_as_run_from_manifest_does(flown: Path,
                                                                      capsys) -> None:
    assert main(["report", str(flown / f"{STEM}.manifest.json"), "--quiet"]) == 0
    edited = _edit(flown, "duration_s", 0.1, rehash=False)
    assert main(["report", str(edited), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "scenario_resolved" in err and "--ignore-hashes" in err
    assert _report_files(edited) == []
    assert main(["report", str(edited), "--quiet", "--ignore-hashes"]) == 0
    assert _report_files(edited) == [f"{STEM}.report.md", f"{STEM}.report.png"]


def test_report_applies_the_memory_limit_before_flying(flown: Path, capsys,
                                                       monkeypatch) -> None:
    # a limit below this small run's needs shows the cap first (with the cap undone this
    # fails by flying the small run, never by taking the memory of the case below)
    small = _edit(flown, "duration_s", 0.1, rehash=True)
    with monkeypatch.context() as m:
        m.setattr(fwa_mj.security, "default_memory_limit", lambda: 10_000)
        assert main(["report", str(small), "--quiet"]) == 2
        assert "--no-limits" in capsys.readouterr().err and _report_files(small) == []
        assert main(["report", str(small), "--quiet", "--no-limits"]) == 0
    assert len(_report_files(small)) == 2
    # the campaign's case, duration_s: 1e6 with a recomputed hash, is refused before any
    # memory is taken (it took 24 GB and the out-of-memory killer)
    edited = _edit(flown, "duration_s", 1e6, rehash=True)
    assert main(["report", str(edited), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "duration_s: expected a run whose histories fit in memory" in err and "GB" in err
    assert _report_files(edited) == []


def test_an_edited_manifest_with_a_recomputed_hash_passes_as_the_docs_say(flown: Path,
                                                                           capsys) -> None:
    # the checksums are unkeyed: an edit with its hash recomputed is not detected. What the
    # file may do is still limited (code, memory), and the docs say what the hashes are for
    edited = _edit(flown, "reference", {"kind": "step", "target_m": [0.0, 0.0, 2.0]},
                   rehash=True)
    again = flown.parent / "again"
    again.mkdir()
    assert main(["run", "--from-manifest", str(edited), "--out", str(again), "--quiet",
                 "--no-record"]) == 0
    flew = json.loads((again / f"{STEM}.manifest.json").read_text())
    assert flew["scenario_resolved"]["reference"]["target_m"] == [0.0, 0.0, 2.0]
    for doc in ("README.md", "docs/design.md", "docs/guides/security.md"):
        text = " ".join((ROOT / doc).read_text().split())
        assert re.search(r"detect accidents\b[^.]{0,40}?, not attacks", text), doc
        assert not re.search(r"tamper-?(proof|evident)|authentic(ated|ity) (of|check)", text,
                             re.IGNORECASE), doc
