"""Keys and options accepted and ignored (issue #25 class 6; docs/design.md, "Hostile input"):
a flat key of a component the scenario does not fly is an error naming that component, a
component's own nested section stays allowed (one file flies on either plant), two sources
for one run are an error, and an option that needs another is refused without it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fwa_mj.cli import main
from fwa_mj.registry import CONTROLLERS, PLANTS
from fwa_mj.scenario import ConfigError, scenario_from_dict, scenario_to_dict

BASE = {"name": "t", "duration_s": 0.2, "evaluation_start_s": 0.0,
        "reference": {"kind": "step", "target_m": [0.0, 0.0, 0.0]}}
YAML = """\
name: t
duration_s: 0.2
evaluation_start_s: 0.0
reference: {kind: step, target_m: [0, 0, 0]}
"""


def _flat_keys_of_others() -> list[tuple[str, str, str, str]]:
    """(slot, flying kind, key, owner) for every registered component's flat key and every
    other component of its slot: the rule is the registry's, not a list of examples."""
    import dataclasses

    out = []
    for slot, registry in (("plant", PLANTS), ("controller", CONTROLLERS)):
        for owner in registry:
            for f in dataclasses.fields(owner.settings):
                spec = f.metadata.get("spec")
                if spec is None or spec.kind == "section":
                    continue
                out += [(slot, other.name, f.name, owner.name) for other in registry
                        if other.name != owner.name]
    return out


_VALUES = {"entry": "somewhere.py:Class", "params": {"gain": 2.0}}


@pytest.mark.parametrize(("slot", "kind", "key", "owner"), _flat_keys_of_others())
def test_a_flat_key_of_a_component_not_flown_is_an_error_naming_it(slot: str, kind: str,
                                                                    key: str,
                                                                    owner: str) -> None:
    value = _VALUES.get(key)
    if value is None:
        pytest.skip(f"no test value for {slot}.{key}")
    with pytest.raises(ConfigError) as err:
        scenario_from_dict({**BASE, slot: {"kind": kind, key: value}})
    text = str(err.value)
    assert f"{slot}.{key}: a key of the {slot} {owner!r}" in text and "ignored" in text


def test_nested_sections_of_other_components_stay_allowed_and_manifests_refly() -> None:
    # one file flies on either plant and with either built-in controller
    sc = scenario_from_dict({**BASE, "plant": {"kind": "reduced",
                                               "mujoco": {"timestep_s": 0.0005}},
                             "controller": {"kind": "pid", "mpc": {"Np": 12}}})
    assert sc.plant.mujoco.timestep_s == 0.0005 and sc.controller.mpc.Np == 12
    # a resolved scenario writes every component's keys at their defaults: it flies again
    again = scenario_from_dict(scenario_to_dict(sc))
    assert scenario_to_dict(again) == scenario_to_dict(sc)


def test_set_chains_and_params_without_entry_are_refused_by_name(tmp_path: Path,
                                                                  capsys) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(YAML)
    out = tmp_path / "out"
    out.mkdir()
    cases = [["--params", "{gain: 2}"],
             ["--set", "controller.entry=x.py:C", "--set", "controller.kind=pid"],
             ["--controller", "pid", "--entry", str(tmp_path / "x.py") + ":C"],
             ["--set", "controller.params.gain=3"]]
    for extra in cases:
        assert main(["run", str(f), "--out", str(out), "--quiet", "--no-record", *extra]) == 2
        err = capsys.readouterr().err
        assert "a key of the controller 'custom'" in err, (extra, err)
    assert list(out.iterdir()) == []


def test_compare_and_sweeps_fly_a_key_only_where_its_component_flies(tmp_path: Path,
                                                                     capsys) -> None:
    (tmp_path / "ctl.py").write_text(
        "import numpy as np\nfrom fwa_mj.control.base import Command\n"
        "class C:\n    def __init__(self, params, ctx):\n"
        "        self.w = ctx.mass_kg * ctx.gravity_mps2\n"
        "    def reset(self, m):\n        pass\n"
        "    def update(self, t, m, r):\n"
        "        return Command(F_B=np.array([0.0, 0.0, self.w]), M_B=np.zeros(3))\n")
    f = tmp_path / "s.yaml"
    f.write_text(YAML + "controller: {kind: custom, entry: 'ctl.py:C', params: {g: 1}}\n")
    out = tmp_path / "out"
    out.mkdir()
    assert main(["compare", str(f), "--plants", "reduced", "--controllers", "pid,custom",
                 "--out", str(out), "--quiet", "--no-record", "--allow-code"]) == 0
    pid = json.loads((out / "t-reduced-pid.manifest.json").read_text())
    custom = json.loads((out / "t-reduced-custom.manifest.json").read_text())
    assert pid["scenario_resolved"]["controller"]["entry"] is None  # not a passenger
    assert custom["scenario_resolved"]["controller"]["entry"].endswith("ctl.py:C")
    # each manifest flies again as it is
    for stem in ("t-reduced-pid", "t-reduced-custom"):
        again = tmp_path / f"again-{stem}"
        again.mkdir()
        assert main(["run", "--from-manifest", str(out / f"{stem}.manifest.json"), "--out",
                     str(again), "--quiet", "--no-record", "--allow-code"]) == 0
    # compare without the custom controller: its keys in the file would be ignored
    assert main(["compare", str(f), "--plants", "reduced", "--controllers", "pid",
                 "--out", str(out), "--quiet", "--no-record", "--force"]) == 2
    assert "a key of the controller 'custom'" in capsys.readouterr().err
    sweep = tmp_path / "sw.yaml"
    sweep.write_text("scenario: s.yaml\nsamples: 1\nparameters:\n"
                     "  - {kind: grid, key: controller.kind, values: [pid, custom]}\n")
    sw_out = tmp_path / "sw"
    sw_out.mkdir()
    assert main(["sweep", str(sweep), "--out", str(sw_out), "--workers", "1", "--quiet",
                 "--allow-code"]) == 0
    rows = (sw_out / "sw.csv").read_text().splitlines()
    assert len(rows) == 3 and all(",completed," in r for r in rows[1:]), rows


def test_two_sources_for_one_run_are_an_error(tmp_path: Path, capsys) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(YAML)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["run", str(f), "--out", str(out), "--quiet", "--no-record"]) == 0
    manifest = out / "t-reduced-ladrc_mpc.manifest.json"
    other = tmp_path / "other.yaml"
    other.write_text(YAML.replace("name: t", "name: other"))
    again = tmp_path / "again"
    again.mkdir()
    assert main(["run", str(other), "--from-manifest", str(manifest), "--out", str(again),
                 "--quiet", "--no-record"]) == 2
    assert "name two runs" in capsys.readouterr().err and list(again.iterdir()) == []


@pytest.mark.parametrize("argv", [
    ["run", "{f}", "--ignore-hashes"],
    ["sweep", "{sw}", "--no-record"],
    ["sweep", "{sw}", "--sample", "0", "--workers", "1"],
    ["trim", "{f}", "--out", "{tmp}"],
    ["trim", "{f}", "--envelope", "--speed", "3"],
])
def test_an_option_without_what_it_needs_is_refused(tmp_path: Path, capsys,
                                                    argv: list[str]) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(YAML)
    sw = tmp_path / "sw.yaml"
    sw.write_text("scenario: s.yaml\nsamples: 1\nparameters:\n"
                  "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n")
    args = [a.format(f=f, sw=sw, tmp=tmp_path) for a in argv]
    assert main(args + ["--quiet"] * (args[0] != "trim")) == 2
    err = capsys.readouterr().err
    assert "works only with" in err and "accepted and ignored" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml", "sw.yaml"]
