"""--set, --entry/--params, validate on sweep files and safe names: the command line reaches
the same loader as a file, with the same types, checks and messages."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from fwa_mj.cli import main
from fwa_mj.outputs import MAX_NAME_CHARS, name_problem

ROOT = Path(__file__).resolve().parent.parent
SCEN = ROOT / "scenarios"
STEP = SCEN / "paper_altitude_step.yaml"
SWEEP = SCEN / "sweeps" / "paper_spiral_robustness.yaml"
TIMING = {"wall_s", "realtime_factor", "median_solve_us", "p99_solve_us"}


def _strip(m):
    if isinstance(m, dict):
        return {k: _strip(v) for k, v in m.items() if k not in TIMING}
    return m


def _with(tmp_path: Path, base: Path, file_name: str, **top: object) -> Path:
    data = yaml.safe_load(base.read_text())
    data.update(top)
    f = tmp_path / file_name
    f.write_text(yaml.safe_dump(data))
    return f


def _errors(capsys) -> list[str]:
    """stderr's lines without the 'fwa-mj: ' prefix the run commands add."""
    return [line.removeprefix("fwa-mj: ") for line in capsys.readouterr().err.splitlines()]


def test_set_is_typed_and_refused_exactly_as_the_file(tmp_path, capsys):
    cases = {"duration_s": "abc", "plant.limits.force_N": "[10, 10]", "seed": "-1",
             "controller.mpc.Nc": "500"}
    for key, text in cases.items():
        assert main(["validate", str(STEP), "--set", f"{key}={text}"]) == 2
        by_flag = capsys.readouterr().err
        data = yaml.safe_load(STEP.read_text())
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = yaml.safe_load(text)
        f = tmp_path / "as_file.yaml"
        f.write_text(yaml.safe_dump(data))
        assert main(["validate", str(f)]) == 2
        by_file = capsys.readouterr().err
        assert by_flag.replace(str(STEP), "F") == by_file.replace(str(f), "F"), key
        assert key in by_flag


def test_set_flow_values_reach_the_scenario(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    assert main(["run", str(STEP), "--set", "plant.limits.force_N=[10,10,12]",
                 "--set", "duration_s=3", "--set", "controller.ladrc.w0_radps=1e1",
                 "--out", str(out), "--no-record", "--quiet"]) == 0
    man = json.loads(next(out.glob("*.manifest.json")).read_text())["scenario_resolved"]
    assert man["plant"]["limits"]["force_N"] == [10.0, 10.0, 12.0]
    assert man["duration_s"] == 3.0 and man["controller"]["ladrc"]["w0_radps"] == 10.0


def test_set_unknown_key_names_the_nearest(capsys):
    assert main(["validate", str(STEP), "--set", "controler.kind=pid"]) == 2
    assert "did you mean 'controller'" in capsys.readouterr().err


def test_set_later_wins_and_overrides_the_flags(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    assert main(["run", str(STEP), "--seed", "3", "--set", "seed=4", "--set", "seed=5",
                 "--set", "duration_s=3", "--out", str(out), "--no-record", "--quiet"]) == 0
    assert json.loads(next(out.glob("*.metrics.json")).read_text())["seed"] == 5


@pytest.mark.parametrize("bad", ["duration_s", "=3", ""])
def test_malformed_set_is_a_usage_error(bad):
    with pytest.raises(SystemExit) as e:
        main(["validate", str(STEP), "--set", bad])
    assert e.value.code == 2


def test_set_value_that_is_not_yaml_is_bad_input(capsys):
    assert main(["validate", str(STEP), "--set", "plant.limits.force_N=[1,"]) == 2
    err = capsys.readouterr().err
    assert "plant.limits.force_N" in err and "not valid scenario YAML" in err
    assert "Traceback" not in err


def test_set_on_compare_and_sweep_reaches_every_run(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    assert main(["compare", str(STEP), "--plants", "reduced", "--set", "duration_s=2.5",
                 "--set", "seed=9", "--out", str(out), "--no-record", "--quiet"]) == 0
    table = json.loads((out / "paper_altitude_step.compare.json").read_text())
    assert table["duration_s"] == 2.5 and table["seeds"] == [9]
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nscenario: {STEP}\nsamples: 2\nparameters:\n"
                     f"  - {{kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}}\n")
    sout = tmp_path / "so"
    sout.mkdir()
    assert main(["sweep", str(sweep), "--set", "duration_s=2.5", "--out", str(sout),
                 "--workers", "1", "--quiet"]) == 0
    summary = json.loads((sout / "s.summary.json").read_text())
    assert {r["t_end_s"] for r in summary["worst_completed"]} <= {2.5}
    rows = (sout / "s.csv").read_text().splitlines()
    assert len(rows) == 3


def test_entry_and_params_fly_like_the_yaml(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    assert main(["run", str(STEP), "--entry", "examples/simple_pd.py:SimplePd", "--params",
                 '{"wn": 4.0, "zeta": 0.9}', "--set", "duration_s=3", "--out", str(a),
                 "--no-record", "--quiet"]) == 0
    f = _with(tmp_path, STEP, "custom.yaml", duration_s=3.0, controller={
        "kind": "custom", "entry": str(ROOT / "examples" / "simple_pd.py") + ":SimplePd",
        "params": {"wn": 4.0, "zeta": 0.9}})
    # the file names code: it flies only when allowed (--entry on the command line is consent)
    assert main(["run", str(f), "--out", str(b), "--no-record", "--quiet"]) == 2
    assert main(["run", str(f), "--out", str(b), "--no-record", "--quiet",
                 "--allow-code"]) == 0
    ma = json.loads((a / "paper_altitude_step-reduced-custom.metrics.json").read_text())
    mb = json.loads((b / "paper_altitude_step-reduced-custom.metrics.json").read_text())
    assert ma["controller"] == "custom" and _strip(ma) == _strip(mb)


def test_params_must_be_a_mapping(capsys):
    assert main(["validate", str(STEP), "--entry", "examples/simple_pd.py:SimplePd",
                 "--params", "[1, 2]"]) == 2
    assert "controller.params: expected a mapping" in capsys.readouterr().err


# ------------------------------------------------------------------------------ validate


def test_validate_checks_a_sweep_file(capsys):
    assert main(["validate", str(SWEEP)]) == 0
    assert "ok (sweep paper_spiral_robustness: 200 samples" in capsys.readouterr().out


def test_validate_reports_a_sweeps_problems_as_sweep_would(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"name: bad\nscenario: {SCEN / 'paper_spiral_disturbed.yaml'}\n"
                   f"samples: 0\nparameters:\n"
                   f"  - {{kind: uniform, key: plant.mass_scal, low: 0.5, high: 2.0}}\n"
                   f"  - {{kind: uniform, key: plant.inertia_scale, low: 2.0, high: 1.0}}\n")
    assert main(["sweep", str(bad), "--out", str(tmp_path), "--quiet"]) == 2
    by_sweep = _errors(capsys)
    assert main(["validate", str(bad)]) == 2
    by_validate = _errors(capsys)
    assert by_sweep == by_validate and len(by_validate) >= 3, by_validate
    assert any("samples" in e for e in by_validate)
    assert any("plant.mass_scal" in e for e in by_validate)


def test_validate_sweep_flag_and_set_on_its_base(tmp_path, capsys):
    plain = tmp_path / "plain.yaml"  # no sweep-only key: checked as a sweep only when told
    plain.write_text("name: plain\n")
    assert main(["validate", str(plain)]) == 2
    assert "reference: expected a reference section" in capsys.readouterr().err
    assert main(["validate", "--sweep", str(plain)]) == 2
    assert "scenario: " in capsys.readouterr().err
    plain.write_text(f"name: plain\nscenario: {STEP}\n")  # 'scenario': a sweep
    assert main(["validate", str(plain)]) == 0
    assert "ok (sweep plain: 1 samples" in capsys.readouterr().out
    assert main(["validate", str(SWEEP), "--set", "duration_s=-1"]) == 2
    assert "duration_s" in capsys.readouterr().err


# ------------------------------------------------------------------------------ names


@pytest.mark.parametrize("name", ["../victim/x", "/abs/x", ".hidden", "a b", "x" * 101, "",
                                  "naïve", "a/b", "a\\b", "..", "x:y"])
def test_unsafe_scenario_names_are_refused_at_load(tmp_path, capsys, name):
    f = _with(tmp_path, STEP, "s.yaml", name=name)
    out = tmp_path / "o"
    out.mkdir()
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{f}: name: expected" in err, err
    assert list(out.iterdir()) == [] and not (tmp_path / "victim").exists()
    assert main(["validate", str(STEP), "--set", f"name={json.dumps(name)}"]) == 2


def test_a_safe_name_at_the_limit_flies(tmp_path):
    name = "A-z_0.9" + "x" * (MAX_NAME_CHARS - 7)
    assert name_problem(name) is None and name_problem(name + "x") is not None
    f = _with(tmp_path, STEP, "s.yaml", name=name, duration_s=3.0)
    out = tmp_path / "o"
    out.mkdir()
    assert main(["run", str(f), "--out", str(out), "--no-record", "--quiet"]) == 0
    assert (out / f"{name}-reduced-ladrc_mpc.metrics.json").exists()


def test_a_file_stem_that_is_not_a_safe_name_is_refused(tmp_path, capsys):
    data = yaml.safe_load(STEP.read_text())
    del data["name"]
    f = tmp_path / "my step.yaml"
    f.write_text(yaml.safe_dump(data))
    assert main(["validate", str(f)]) == 2
    assert "name: expected only the characters" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["../x", ".s", "x" * 90])
def test_unsafe_sweep_names_are_refused(tmp_path, capsys, name):
    f = tmp_path / "s.yaml"
    f.write_text(f"name: {json.dumps(name)}\nscenario: {STEP}\nsamples: 2\n")
    assert main(["validate", str(f)]) == 2
    assert f"{f}: name: expected" in capsys.readouterr().err


def test_sweep_samples_replaces_the_files_count(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    assert main(["sweep", str(SWEEP), "--samples", "2", "--set", "duration_s=2.5", "--out",
                 str(out), "--workers", "1", "--quiet"]) == 0
    assert len((out / "paper_spiral_robustness.csv").read_text().splitlines()) == 3
    summary = json.loads((out / "paper_spiral_robustness.summary.json").read_text())
    assert "--samples 2" in json.dumps(summary)  # the refly commands fly the same samples
