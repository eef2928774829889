"""`fwa-mj list` names every shipped scenario and sweep (as `fwa-mj run` takes them) and every
registered plant, controller and estimator."""

from __future__ import annotations

from pathlib import Path

from fwa_mj import cli, registry
from fwa_mj.cli.listing import shipped_scenarios
from fwa_mj.scenario import find_scenario

ROOT = Path(__file__).resolve().parent.parent


def test_every_shipped_file_is_listed_by_a_name_run_finds(monkeypatch) -> None:
    files = sorted((ROOT / "scenarios").rglob("*.yaml"))
    listed = shipped_scenarios()
    assert len(listed) == len(files)
    monkeypatch.chdir(ROOT)
    for name, description in listed:
        assert find_scenario(name).resolve() in files, name
        assert description, name  # every shipped file says what it shows


def test_every_registered_component_is_listed(capsys) -> None:
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for name in (*registry.plants(), *registry.controllers(), *registry.estimators()):
        assert f"\n  {name} " in out, name
    assert cli.main(["list", "plants"]) == 0
    only = capsys.readouterr().out
    assert only.startswith("plants:") and "controllers:" not in only
