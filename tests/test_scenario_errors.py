"""Bad input: every kind is answered by exit code 2, a message naming the file and key, and no
output files (issues #2 item 10 and #6 item 7)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fwa_mj.cli import main

BASE = """\
name: t
duration_s: 1.0
evaluation_start_s: 0.0
reference: {kind: helix}
"""


def _run(tmp_path: Path, text: str | bytes, capsys, *extra: str) -> tuple[int, str, Path]:
    f = tmp_path / "s.yaml"
    if isinstance(text, bytes):
        f.write_bytes(text)
    else:
        f.write_text(text)
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    code = main(["run", str(f), "--out", str(out), "--no-record", "--quiet", *extra])
    return code, capsys.readouterr().err, out


CASES = {
    # name: (yaml text, words the message must contain)
    "negative duration": (BASE.replace("1.0", "-1.0"), ["duration_s", "> 0"]),
    "zero duration": (BASE.replace("1.0", "0"), ["duration_s", "got 0"]),
    "nan duration": (BASE.replace("1.0", ".nan"), ["duration_s", ".nan"]),
    "inf duration": (BASE.replace("1.0", ".inf"), ["duration_s", ".inf"]),
    "unknown controller": (BASE + "controller: {kind: lqr}\n", ["controller.kind", "lqr"]),
    "unknown plant": (BASE + "plant: {kind: xplane}\n", ["plant.kind", "xplane"]),
    "misspelt key": (BASE + "controler: {kind: pid}\n", ["controler", "did you mean 'controller'"]),
    "gain as string": (BASE + "controller: {ladrc: {w0_radps: fast}}\n",
                       ["controller.ladrc.w0_radps", "'fast'"]),
    "gain as boolean": (BASE + "controller: {ladrc: {w0_radps: true}}\n",
                        ["controller.ladrc.w0_radps", "boolean"]),
    "gain nan": (BASE + "controller: {ladrc: {w0_radps: .nan}}\n",
                 ["controller.ladrc.w0_radps", ".nan"]),
    "missing reference": ("duration_s: 1.0\nevaluation_start_s: 0\n",
                          ["reference", "expected a reference"]),
    "figure-8 zero period": ("duration_s: 1.0\nreference: {kind: figure8, period_s: 0}\n",
                             ["reference.period_s", "> 0"]),
    "horizon 0": (BASE + "controller: {mpc: {Np: 0}}\n", ["controller.mpc.Np", ">= 1"]),
    "horizon -3": (BASE + "controller: {mpc: {Np: -3}}\n", ["controller.mpc.Np"]),
    "horizon 10.5": (BASE + "controller: {mpc: {Np: 10.5}}\n",
                     ["controller.mpc.Np", "whole number"]),
    "horizon 1e6": (BASE + "controller: {mpc: {Np: 1000000}}\n", ["controller.mpc.Np", "<= 500"]),
    "Nc > Np": (BASE + "controller: {mpc: {Np: 10, Nc: 50}}\n", ["controller.mpc.Nc", "Nc <= Np"]),
    "w0 ts >= 2": (BASE + "controller: {ladrc: {w0_radps: 250}}\n",
                   ["controller.ladrc.w0_radps", "spectral radius"]),
    "unstable w0 (radius)": (BASE + "controller: {ladrc: {w0_radps: 75}}\n",
                             ["controller.ladrc.w0_radps", "spectral radius"]),
    "control period not a multiple of the physics step": (
        BASE + "control_period_s: 0.01\nplant: {kind: mujoco, mujoco: {timestep_s: 0.003}}\n",
        ["plant.mujoco.timestep_s", "whole number"]),
    "missing model file": (BASE + "plant: {kind: mujoco, mujoco: {model: nowhere.xml}}\n",
                           ["plant.mujoco.model", "does not exist"]),
    "negative timestep": (BASE + "plant: {mujoco: {timestep_s: -0.001}}\n",
                          ["plant.mujoco.timestep_s", "> 0"]),
    "negative noise sigma": (BASE + "noise: {position_sigma_m: -0.1}\n",
                             ["noise.position_sigma_m", ">= 0"]),
    "seed -1": (BASE + "seed: -1\n", ["seed", ">= 0"]),
    "seed 1.5": (BASE + "seed: 1.5\n", ["seed", "whole number"]),
    "seed abc": (BASE + "seed: abc\n", ["seed", "'abc'"]),
    "alias bomb": ('a: &a ["x","x","x"]\nb: &b [*a,*a,*a]\nc: [*b,*b,*b]\n' + BASE,
                   ["aliases"]),
    "duplicate keys": (BASE + "duration_s: 2.0\n", ["duplicate key", "duration_s"]),
    "python tag": (BASE + "x: !!python/object/apply:os.system ['true']\n", ["tag"]),
    "empty file": ("", ["empty"]),
    "top-level list": ("- 1\n- 2\n", ["mapping", "list"]),
    "vector of wrong size": (BASE + "initial: {position_m: [0, 1]}\n",
                             ["initial.position_m", "3 numbers"]),
    "duration not a whole number of periods": (BASE.replace("1.0", "1.005"),
                                               ["duration_s", "whole number of control periods"]),
    "custom without entry": (BASE + "controller: {kind: custom}\n", ["controller.entry"]),
    "custom entry that does not import": (
        BASE + "controller: {kind: custom, entry: 'no_such_module_x:Ctrl'}\n",
        ["controller", "no_such_module_x"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_exit_2_names_key_and_writes_nothing(tmp_path, capsys, case):
    text, words = CASES[case]
    code, err, out = _run(tmp_path, text, capsys)
    assert code == 2, err
    assert "s.yaml" in err, err
    for w in words:
        assert w in err, f"{w!r} not in: {err}"
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("kind", ["broken", "negative timestep"])
def test_bad_model_file_is_bad_input(tmp_path, capsys, kind):
    root = Path(__file__).resolve().parent.parent
    xml = (root / "models" / "ornithopter.xml").read_text()
    if kind == "broken":
        xml = xml.replace("</worldbody>", "", 1)
        words = ["cannot load"]
    else:
        xml = xml.replace('<option timestep="0.0005"', '<option timestep="-0.001"', 1)
        words = ["timestep", "-0.001"]
    model = tmp_path / "bad.xml"
    model.write_text(xml)
    code, err, out = _run(tmp_path, BASE + f"plant: {{kind: mujoco, mujoco: {{model: {model}}}}}\n",
                          capsys)
    assert code == 2 and "plant.mujoco.model" in err and "s.yaml" in err
    for w in words:
        assert w in err, err
    assert list(out.iterdir()) == []


def test_all_errors_in_a_file_are_reported_at_once(tmp_path, capsys):
    code, err, _ = _run(tmp_path, BASE + "seed: -1\nnoise: {position_sigma_m: -1}\ncontroler: 1\n",
                        capsys)
    assert code == 2
    assert "seed" in err and "noise.position_sigma_m" in err and "controler" in err


def test_number_written_without_a_dot_is_accepted(tmp_path, capsys):
    # YAML 1.1 reads 1e-3 as a string: the loader accepts it as the number it obviously is.
    from fwa_mj.scenario import load_scenario

    f = tmp_path / "s.yaml"
    f.write_text(BASE + "plant: {mujoco: {timestep_s: 5e-4}}\ncontrol_period_s: 1e-2\n")
    sc = load_scenario(f)
    assert sc.plant.mujoco.timestep_s == 5e-4 and sc.control_period_s == 0.01


def test_file_over_1mb_is_refused(tmp_path, capsys):
    code, err, _ = _run(tmp_path, BASE + "#" + "x" * 1_100_000 + "\n", capsys)
    assert code == 2 and "bytes" in err


def test_output_folder_missing_or_unwritable(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text(BASE)
    code = main(["run", str(f), "--out", str(tmp_path / "nope"), "--no-record", "--quiet"])
    assert code == 2 and "does not exist" in capsys.readouterr().err
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # root ignores permissions: make it a file instead
            ro.chmod(0o700)
            ro.rmdir()
            ro.write_text("")
        code = main(["run", str(f), "--out", str(ro), "--no-record", "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and ("not writable" in err or "not a folder" in err), err
    finally:
        if ro.is_dir():
            ro.chmod(0o700)


def test_output_path_equal_to_scenario_path_is_refused(tmp_path, capsys):
    # a scenario file named like the run's metrics file, in the output folder
    f = tmp_path / "t-reduced-ladrc_mpc.metrics.json"
    f.write_text(BASE)
    code = main(["run", str(f), "--out", str(tmp_path), "--no-record", "--quiet", "--force"])
    assert code == 2 and "scenario file itself" in capsys.readouterr().err
    assert f.read_text() == BASE


def test_existing_results_are_not_overwritten_without_force(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text(BASE.replace("1.0", "0.2"))
    out = tmp_path / "o"
    out.mkdir()
    assert main(["run", str(f), "--out", str(out), "--no-record", "--quiet"]) == 0
    before = (out / "t-reduced-ladrc_mpc.metrics.json").read_text()
    assert main(["run", str(f), "--out", str(out), "--no-record", "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "t-reduced-ladrc_mpc.metrics.json").read_text() == before
    assert main(["run", str(f), "--out", str(out), "--no-record", "--quiet", "--force"]) == 0


def test_validate_reports_bad_and_good_files(tmp_path, capsys):
    good = tmp_path / "good.yaml"
    good.write_text(BASE)
    bad = tmp_path / "bad.yaml"
    bad.write_text(BASE + "seed: -1\n")
    assert main(["validate", str(good)]) == 0
    assert main(["validate", str(good), str(bad)]) == 2
    assert "bad.yaml: seed" in capsys.readouterr().err


def test_shipped_scenarios_validate():
    shipped = sorted((Path(__file__).parent.parent / "scenarios").glob("*.yaml"))
    assert len(shipped) >= 4
    assert main(["validate", *map(str, shipped)]) == 0


def test_results_are_written_with_ordinary_permissions(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(BASE.replace("1.0", "0.1"))
    out = tmp_path / "o"
    out.mkdir()
    assert main(["run", str(f), "--out", str(out), "--no-record", "--quiet"]) == 0
    mode = (out / "t-reduced-ladrc_mpc.metrics.json").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask
    assert not list(out.glob(".*.tmp"))  # no temporary file left behind
