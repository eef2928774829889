"""Hostile input (issue #14, items 1, 4, 5, 6, 7, 8): each class is answered by an exit code, a
message naming the file and key, and either no files or a complete set of them."""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from fwa_mj.cli import main
from fwa_mj.control.base import Command, SignalInterrupt
from fwa_mj.histories import TelemetryLog
from fwa_mj.registry import Telemetry
from fwa_mj.scenario import load_scenario
from fwa_mj.security import history_bytes, require_code_allowed, scenario_code
from fwa_mj.sim import ExitStatus, simulate
from fwa_mj.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "models" / "ornithopter.xml"

BASE = """\
name: t
duration_s: 1.0
evaluation_start_s: 0.0
reference: {kind: step, target_m: [0, 0, 0]}
"""

# a controller file that leaves a marker when it is imported: proof that code ran
PAYLOAD = """\
from pathlib import Path
import numpy as np
from fwa_mj.control.base import Command
Path(__file__).with_name("imported.marker").write_text("ran")

class Hover:
    def __init__(self, params, ctx):
        self.w = ctx.mass_kg * ctx.gravity_mps2
    def reset(self, measurement):
        pass
    def update(self, t, measurement, reference):
        return Command(F_B=np.array([0.0, 0.0, self.w]), M_B=np.zeros(3))

class NotAController:
    def __init__(self, params, ctx):
        pass
"""


def _files(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir())


def _out(tmp_path: Path, name: str = "out") -> Path:
    out = tmp_path / name
    out.mkdir()
    return out


def _payload_scenario(tmp_path: Path, cls: str = "Hover") -> Path:
    (tmp_path / "payload.py").write_text(PAYLOAD)
    f = tmp_path / "s.yaml"
    f.write_text(BASE + f"controller: {{kind: custom, entry: 'payload.py:{cls}'}}\n")
    return f


# ------------------------------------------------------------------ 1. code only when allowed


def test_a_scenario_naming_code_is_refused_without_allow_code_and_nothing_runs(
        tmp_path: Path, capsys) -> None:
    f = _payload_scenario(tmp_path)
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "s.yaml: controller.entry" in err and "payload.py:Hover" in err
    assert "--allow-code" in err and "like a script" in err
    assert not (tmp_path / "imported.marker").exists()  # the payload was never imported
    assert _files(out) == []
    assert main(["run", str(f), "--out", str(out), "--quiet", "--no-record",
                 "--allow-code"]) == 0
    assert (tmp_path / "imported.marker").exists()
    assert _files(out) == ["t-reduced-custom.manifest.json", "t-reduced-custom.metrics.json"]


def test_a_manifest_naming_code_is_refused_without_allow_code(tmp_path: Path, capsys) -> None:
    f = _payload_scenario(tmp_path)
    first = _out(tmp_path, "first")
    assert main(["run", str(f), "--out", str(first), "--quiet", "--no-record",
                 "--allow-code"]) == 0
    (tmp_path / "imported.marker").unlink()
    again = _out(tmp_path, "again")
    manifest = first / "t-reduced-custom.manifest.json"
    assert main(["run", "--from-manifest", str(manifest), "--out", str(again), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "manifest.json: controller.entry" in err and "--allow-code" in err
    assert not (tmp_path / "imported.marker").exists() and _files(again) == []


def test_a_report_refuses_to_refly_a_manifest_naming_code_without_allow_code(
        tmp_path: Path, capsys) -> None:
    f = _payload_scenario(tmp_path)
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet", "--no-record",
                 "--allow-code"]) == 0
    (tmp_path / "imported.marker").unlink()
    assert main(["report", str(out / "t-reduced-custom.metrics.json"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "manifest.json: controller.entry" in err and "--allow-code" in err
    assert not (tmp_path / "imported.marker").exists()
    assert _files(out) == ["t-reduced-custom.manifest.json", "t-reduced-custom.metrics.json"]


def test_compare_and_sweep_refuse_code_without_allow_code(tmp_path: Path, capsys) -> None:
    f = _payload_scenario(tmp_path)
    out = _out(tmp_path)
    assert main(["compare", str(f), "--controllers", "custom", "--plants", "reduced",
                 "--out", str(out), "--quiet"]) == 2
    assert "controller.entry" in capsys.readouterr().err
    sweep = tmp_path / "sw.yaml"
    sweep.write_text("scenario: s.yaml\nsamples: 2\nparameters:\n"
                     "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n")
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "sw.yaml: controller.entry" in err and "--allow-code" in err
    # a grid that switches to the custom controller names its code too
    plain = tmp_path / "plain.yaml"
    plain.write_text(BASE + "controller: {entry: 'payload.py:Hover'}\n")
    grid = tmp_path / "grid.yaml"
    grid.write_text("scenario: plain.yaml\nsamples: 1\nparameters:\n"
                    "  - {kind: grid, key: controller.kind, values: [pid, custom]}\n")
    assert main(["sweep", str(grid), "--out", str(out), "--workers", "1", "--quiet"]) == 2
    assert "payload.py:Hover" in capsys.readouterr().err
    assert not (tmp_path / "imported.marker").exists() and _files(out) == []


def test_validate_reports_the_code_and_imports_it_only_when_allowed(tmp_path: Path,
                                                                    capsys) -> None:
    f = _payload_scenario(tmp_path)
    assert main(["validate", str(f)]) == 0
    said = capsys.readouterr().out
    assert "controller.entry: runs Python code" in said and "payload.py:Hover" in said
    assert not (tmp_path / "imported.marker").exists()
    assert main(["validate", "--allow-code", str(f)]) == 0
    assert "implements the controller protocol" in capsys.readouterr().out
    assert (tmp_path / "imported.marker").exists()
    bad = _payload_scenario(tmp_path, "NotAController")
    assert main(["validate", "--allow-code", str(bad)]) == 2
    assert "does not implement the controller protocol" in capsys.readouterr().err
    missing = _payload_scenario(tmp_path, "Nowhere")
    assert main(["validate", "--allow-code", str(missing)]) == 2
    assert "has no 'Nowhere'" in capsys.readouterr().err


def test_a_controller_file_that_is_a_fifo_is_refused_without_opening_it(tmp_path: Path,
                                                                         capsys) -> None:
    os.mkfifo(tmp_path / "payload.py")  # an import would block on it forever
    f = tmp_path / "s.yaml"
    f.write_text(BASE + "controller: {kind: custom, entry: 'payload.py:Hover'}\n")
    for argv in (["validate", str(f)], ["validate", "--allow-code", str(f)],
                 ["run", str(f), "--allow-code", "--out", str(_out(tmp_path))]):
        assert main(argv) == 2
        assert "s.yaml: controller.entry" in capsys.readouterr().err
    assert _files(tmp_path / "out") == []


def test_a_registered_controller_names_no_code() -> None:
    sc = load_scenario(ROOT / "scenarios" / "paper_spiral.yaml")
    assert scenario_code(sc) == []
    require_code_allowed([sc], "x", allow_code=False)  # nothing to refuse


# ------------------------------------------------------------- 4. any controller output


BAD_OUTPUTS = {
    # name: (update body, words of the reason)
    "None": ("return None", "returned NoneType, not a Command"),
    "wrong shape": ("return Command(F_B=np.zeros(2), M_B=np.zeros(3))", "shape (2,)"),
    "strings": ("return Command(F_B=['a', 'b', 'c'], M_B=np.zeros(3))", "Command.F_B"),
    "object": ("return Command(F_B=object(), M_B=np.zeros(3))", "Command.F_B"),
    "euler_ref shape": ("return Command(F_B=self.f, M_B=np.zeros(3), euler_ref=np.zeros(4))",
                        "Command.euler_ref"),
    "telemetry not numbers": ("return Command(F_B=self.f, M_B=np.zeros(3), "
                              "telemetry={'x': 'text'})", "telemetry 'x'"),
    "telemetry changes shape": ("return Command(F_B=self.f, M_B=np.zeros(3), "
                                "telemetry={'x': np.zeros(2)})",
                                "expected shape (1,)"),
    "telemetry not a mapping": ("return Command(F_B=self.f, M_B=np.zeros(3), telemetry=[1])",
                                "Command.telemetry"),
    "huge telemetry": ("return Command(F_B=self.f, M_B=np.zeros(3), "
                       "telemetry={'y': np.zeros(10**6)})", "at most 64"),
    "raises": ("raise ZeroDivisionError('my bug')", "raised ZeroDivisionError: my bug"),
    "sys.exit": ("import sys; sys.exit(0)", "raised SystemExit"),
    "KeyboardInterrupt": ("raise KeyboardInterrupt", "raised KeyboardInterrupt"),
    "GeneratorExit": ("raise GeneratorExit", "raised GeneratorExit"),
}


def _controller(tmp_path: Path, body: str) -> Path:
    (tmp_path / "ctl.py").write_text(
        "import numpy as np\nfrom fwa_mj.control.base import Command\n"
        "class C:\n"
        "    def __init__(self, params, ctx):\n"
        "        self.f = np.array([0.0, 0.0, ctx.mass_kg * ctx.gravity_mps2])\n"
        "    def reset(self, measurement):\n"
        "        pass\n"
        "    def update(self, t, measurement, reference):\n"
        "        if t < 0.5:\n"
        "            return Command(F_B=self.f, M_B=np.zeros(3), telemetry={'x': [0.0]})\n"
        f"        {body}\n")
    f = tmp_path / "s.yaml"
    f.write_text(BASE + "controller: {kind: custom, entry: 'ctl.py:C'}\n")
    return f


@pytest.mark.parametrize("case", list(BAD_OUTPUTS))
def test_any_controller_output_ends_the_run_as_invalid_keeping_what_flew(
        tmp_path: Path, capsys, case: str) -> None:
    body, words = BAD_OUTPUTS[case]
    f = _controller(tmp_path, body)
    out = _out(tmp_path)
    record = ["--no-record"] if case != "sys.exit" else []  # one case keeps its recording
    code = main(["run", str(f), "--out", str(out), "--quiet", "--allow-code", *record])
    err = capsys.readouterr().err
    assert code == 2, err
    m = json.loads((out / "t-reduced-custom.metrics.json").read_text())
    assert m["status"] == "invalid" and words in m["reason"], m["reason"]
    assert "t = 0.500 s" in m["reason"] and m["t_end_s"] == pytest.approx(0.5)
    assert words in err
    expected = {"t-reduced-custom.manifest.json", "t-reduced-custom.metrics.json"}
    if not record:
        expected.add("t-reduced-custom.rrd")
        assert (out / "t-reduced-custom.rrd").stat().st_size > 0
    assert set(_files(out)) == expected


def test_a_controller_that_fails_before_the_first_period_keeps_an_empty_complete_set(
        tmp_path: Path, capsys) -> None:
    (tmp_path / "ctl.py").write_text(
        "class C:\n"
        "    def __init__(self, params, ctx):\n        pass\n"
        "    def reset(self, measurement):\n        raise RuntimeError('boom at reset')\n"
        "    def update(self, t, measurement, reference):\n        pass\n")
    f = tmp_path / "s.yaml"
    f.write_text(BASE + "controller: {kind: custom, entry: 'ctl.py:C'}\n")
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet", "--allow-code"]) == 2
    assert "boom at reset" in capsys.readouterr().err
    m = json.loads((out / "t-reduced-custom.metrics.json").read_text())
    assert m["status"] == "invalid" and m["t_end_s"] == 0
    assert _files(out) == ["t-reduced-custom.manifest.json", "t-reduced-custom.metrics.json",
                           "t-reduced-custom.rrd"]


@pytest.mark.parametrize("where", ["import", "constructor"])
def test_a_controller_that_calls_sys_exit_while_being_built_is_bad_input(
        tmp_path: Path, capsys, where: str) -> None:
    at_import = "import sys\nsys.exit(0)\n" if where == "import" else ""
    in_init = "        import sys; sys.exit(0)\n" if where == "constructor" else "        pass\n"
    (tmp_path / "ctl.py").write_text(at_import + "class C:\n    def __init__(self, p, c):\n"
                                     + in_init)
    f = tmp_path / "s.yaml"
    f.write_text(BASE + "controller: {kind: custom, entry: 'ctl.py:C'}\n")
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet", "--allow-code"]) == 2
    assert "SystemExit" in capsys.readouterr().err and _files(out) == []


def test_a_nan_command_ends_the_run_as_invalid(tmp_path: Path, capsys) -> None:
    f = _controller(tmp_path, "return Command(F_B=self.f * np.nan, M_B=np.zeros(3))")
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet", "--allow-code",
                 "--no-record"]) == 2
    m = json.loads((out / "t-reduced-custom.metrics.json").read_text())
    assert m["status"] == "invalid"
    assert m["reason"].startswith("the controller returned a non-finite command at t = ")
    assert "non-finite command" in capsys.readouterr().err


class _Raiser:
    """Holds the origin, then raises `exc` at t = 0.2 s (after `before` is called)."""

    def __init__(self, exc: BaseException, before=lambda: None):
        self.exc, self.before = exc, before

    def reset(self, measurement) -> None:
        pass

    def update(self, t, measurement, reference) -> Command:
        if t >= 0.2:
            self.before()
            raise self.exc
        return Command(F_B=np.array([0.0, 0.0, 0.6 * 9.8]), M_B=np.zeros(3))


def test_a_keyboard_interrupt_is_a_ctrl_c_only_when_a_signal_arrived() -> None:
    sc = load_scenario(ROOT / "scenarios" / "paper_spiral.yaml", {"duration_s": 1.0,
                                                                  "evaluation_start_s": 0.0})
    flag = {"set": False}

    def stop() -> bool:
        return flag["set"]

    own = simulate(sc, stop=stop, controller=_Raiser(KeyboardInterrupt()))
    assert own.status is ExitStatus.INVALID and "no signal arrived" in own.reason

    def signal_arrives() -> None:
        flag["set"] = True

    real = simulate(sc, stop=stop, controller=_Raiser(KeyboardInterrupt(), signal_arrives))
    assert real.status is ExitStatus.INTERRUPTED
    flag["set"] = False
    osqp = simulate(sc, stop=stop, controller=_Raiser(SignalInterrupt("caught by OSQP")))
    assert osqp.status is ExitStatus.INTERRUPTED


def test_telemetry_log_refuses_what_it_cannot_hold_and_writes_nothing_of_it() -> None:
    log = TelemetryLog([Telemetry("count", dtype="int")], 4)
    log.put(0, {"count": 3, "v": [1.0, 2.0]})
    for bad, words in (({"count": np.nan}, "whole numbers"), ({"count": 1.5}, "whole numbers"),
                       ({"v": [1.0]}, "expected shape (2,)"), ({"v": [[1], [2, 3]]}, "numbers"),
                       ({"v": [1 + 2j, 0]}, "numbers"), ({3: 1.0}, "strings"),
                       ({"w": 10**30}, "numbers")):
        with pytest.raises((TypeError, ValueError), match=re.escape(words)):
            log.put(1, bad)
    assert log.arrays["count"].tolist() == [3, 0, 0, 0]
    assert np.isnan(log.arrays["v"][1:]).all() and "w" not in log.arrays


@pytest.mark.parametrize("value, words", [
    (".nan", "expected a finite number (manifests are strict JSON)"),
    ("[1, .inf]", "controller.params.gain[1]"),
    ("!!binary aGVsbG8=", "YAML tags"),
])
def test_params_strict_json_cannot_hold_are_refused_at_load(tmp_path: Path, capsys, value: str,
                                                            words: str) -> None:
    _payload_scenario(tmp_path)
    f = tmp_path / "p.yaml"
    f.write_text(BASE + f"controller:\n  kind: custom\n  entry: 'payload.py:Hover'\n"
                        f"  params:\n    gain: {value}\n")
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet", "--allow-code"]) == 2
    assert words in capsys.readouterr().err
    assert _files(out) == [] and not (tmp_path / "imported.marker").exists()


def test_a_date_in_params_is_a_string_and_the_manifest_is_written(tmp_path: Path) -> None:
    _payload_scenario(tmp_path)
    f = tmp_path / "p.yaml"
    f.write_text(BASE + "controller:\n  kind: custom\n  entry: 'payload.py:Hover'\n"
                        "  params: {built: 2024-01-01}\n")
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet", "--allow-code",
                 "--no-record"]) == 0
    m = json.loads((out / "t-reduced-custom.manifest.json").read_text())
    assert m["scenario_resolved"]["controller"]["params"] == {"built": "2024-01-01"}


# ------------------------------------------------------------------- 5. resource limits


def test_history_memory_is_estimated_and_a_huge_run_refused(tmp_path: Path, capsys) -> None:
    sc = load_scenario(ROOT / "scenarios" / "paper_spiral.yaml")
    n = round(sc.duration_s / sc.control_period_s)
    assert history_bytes(sc) % n == 0  # periods x numbers per period x 8 bytes
    twice = load_scenario(ROOT / "scenarios" / "paper_spiral.yaml",
                          {"duration_s": 2 * sc.duration_s})
    assert history_bytes(twice) == 2 * history_bytes(sc)
    f = tmp_path / "long.yaml"
    f.write_text(BASE.replace("duration_s: 1.0", "duration_s: 1000000"))
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "long.yaml: duration_s" in err and "GB" in err and "--no-limits" in err
    assert _files(out) == []


def test_workers_seeds_and_samples_are_capped(tmp_path: Path, capsys) -> None:
    out = _out(tmp_path)
    (tmp_path / "s.yaml").write_text(BASE)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text("scenario: s.yaml\nsamples: 200000\nparameters:\n"
                     "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n")
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet"]) == 2
    assert "at most 100000 samples" in capsys.readouterr().err
    many = (os.cpu_count() or 1) + 1
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", str(many)]) == 2
    assert f"at most {os.cpu_count()} workers" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "s.yaml"), "--seeds", "2000000000", "--out",
                 str(out)]) == 2
    assert "--seeds: expected at most 1000 seeds" in capsys.readouterr().err
    assert _files(out) == []


def test_a_sweep_sample_too_big_for_memory_lands_as_invalid_without_flying(
        tmp_path: Path) -> None:
    (tmp_path / "s.yaml").write_text(BASE.replace("duration_s: 1.0", "duration_s: 0.3"))
    sweep = tmp_path / "study.yaml"
    sweep.write_text("scenario: s.yaml\nsamples: 2\nseed: 3\nparameters:\n"
                     "  - {kind: grid, key: duration_s, values: [0.1, 0.2, 0.3]}\n")
    study = load_sweep(sweep)
    limit = history_bytes(load_scenario(tmp_path / "s.yaml", {"duration_s": 0.2}))
    done = run_sweep(study, _out(tmp_path), workers=1, memory_limit_bytes=limit)
    assert done.complete
    for row in done.rows:
        big = row["params"]["duration_s"] > 0.2 + 1e-9
        assert (row["status"] == "invalid") == big, row
        assert ("fit in memory" in row["reason"]) == big
    assert sum(r["status"] == "invalid" for r in done.rows) == 2


def _model(tmp_path: Path, asset: str = "", compiler: str = "", edit=lambda x: x) -> Path:
    xml = MODEL.read_text()
    if compiler:
        xml = xml.replace('<compiler angle="radian"', f'<compiler {compiler} angle="radian"', 1)
    if asset:
        xml = xml.replace("<worldbody>", f"<asset>{asset}</asset>\n  <worldbody>", 1)
    path = tmp_path / "m.xml"
    path.write_text(edit(xml))
    return path


def _validate_model(tmp_path: Path, model: Path, capsys) -> tuple[int, str]:
    f = tmp_path / "mj.yaml"
    f.write_text(BASE + f"plant: {{kind: mujoco, mujoco: {{model: {model}}}}}\n")
    code = main(["validate", str(f)])
    return code, capsys.readouterr().err


def test_a_model_that_is_a_fifo_is_refused(tmp_path: Path, capsys) -> None:
    os.mkfifo(tmp_path / "m.xml")
    code, err = _validate_model(tmp_path, tmp_path / "m.xml", capsys)
    assert code == 2 and "m.xml' is not a regular file" in err


def test_files_of_an_included_file_are_found_beside_it_as_mujoco_finds_them(
        tmp_path: Path, capsys) -> None:
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "inner.xml").write_text(
        '<mujoco><asset><mesh name="w" file="wing.stl"/></asset></mujoco>')
    os.mkfifo(tmp_path / "parts" / "wing.stl")
    model = _model(tmp_path, edit=lambda x: x.replace(
        "<worldbody>", '<include file="parts/inner.xml"/>\n<worldbody>', 1))
    code, err = _validate_model(tmp_path, model, capsys)
    assert code == 2 and "parts/wing.stl" in err and "not a regular file" in err


def test_a_model_with_includes_flies_and_its_manifest_hashes_every_file(tmp_path: Path) -> None:
    from fwa_mj.manifest import build_manifest

    xml = MODEL.read_text()
    start, end = xml.index("<actuator>"), xml.index("</actuator>") + len("</actuator>")
    (tmp_path / "actuators.xml").write_text(f"<mujoco>{xml[start:end]}</mujoco>")
    (tmp_path / "m.xml").write_text(xml[:start] + '<include file="actuators.xml"/>' + xml[end:])
    sc = load_scenario(ROOT / "scenarios" / "mujoco_hover.yaml",
                       {"plant.mujoco.model": str(tmp_path / "m.xml")})
    files = build_manifest(sc, None)["flown_file_sha256"]
    assert set(files) == {str(tmp_path / "m.xml"), str(tmp_path / "actuators.xml")}


def test_a_mesh_that_is_a_fifo_is_refused_before_mujoco_opens_it(tmp_path: Path,
                                                                  capsys) -> None:
    (tmp_path / "meshes").mkdir()
    os.mkfifo(tmp_path / "meshes" / "wing.stl")
    model = _model(tmp_path, '<mesh name="w" file="wing.stl"/>', 'meshdir="meshes"')
    code, err = _validate_model(tmp_path, model, capsys)  # would hang inside MuJoCo
    assert code == 2 and "mj.yaml: plant.mujoco.model" in err
    assert "meshes/wing.stl" in err and "not a regular file" in err


def test_included_and_texture_files_are_checked_through_the_compiler_folders(
        tmp_path: Path, capsys) -> None:
    (tmp_path / "tex").mkdir()
    (tmp_path / "assets").mkdir()
    os.mkfifo(tmp_path / "tex" / "skin.png")
    os.mkfifo(tmp_path / "assets" / "h.png")
    (tmp_path / "part.xml").write_text('<mujoco><asset><hfield name="h" file="h.png"/>'
                                       '</asset></mujoco>')
    model = _model(tmp_path, '<texture name="t" type="2d" file="skin.png"/>',
                   'assetdir="assets" texturedir="tex"',
                   lambda x: x.replace("<worldbody>", '<include file="part.xml"/>\n<worldbody>',
                                       1))
    code, err = _validate_model(tmp_path, model, capsys)
    assert code == 2
    assert "tex/skin.png" in err and "not a regular file" in err
    assert "<hfield> file" in err and "assets/h.png" in err  # hfields follow meshdir=assetdir


@pytest.mark.parametrize("asset, words", [
    ('<hfield name="h" nrow="100000" ncol="100000" size="1 1 1 1"/>', "10000000000 cells"),
    ('<texture name="t" type="2d" builtin="checker" width="100000" height="100000"/>',
     "10000000000 pixels"),
])
def test_huge_height_fields_and_textures_are_refused(tmp_path: Path, capsys, asset: str,
                                                     words: str) -> None:
    code, err = _validate_model(tmp_path, _model(tmp_path, asset), capsys)
    assert code == 2 and words in err and "at most 16777216" in err


def test_a_png_height_field_of_huge_dimensions_is_refused(tmp_path: Path, capsys) -> None:
    import struct

    header = b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + struct.pack(
        ">II", 70000, 70000)
    (tmp_path / "h.png").write_bytes(header + b"\0" * 16)  # tiny file, 4.9e9 pixels
    code, err = _validate_model(tmp_path, _model(tmp_path, '<hfield name="h" file="h.png" '
                                                           'size="1 1 1 1"/>'), capsys)
    assert code == 2 and "PNG of 4900000000 pixels" in err


def test_a_model_lacking_the_rigs_names_is_refused_with_them_listed(tmp_path: Path,
                                                                    capsys) -> None:
    def strip(xml: str) -> str:
        return (xml.replace('<site name="tail_h_cp" pos="0.04 0 0"/>', "")
                .replace('name="force_x"', 'name="thrust"')
                .replace('<gyro name="com_gyro" site="com"/>', ""))

    model = _model(tmp_path, edit=strip)
    code, err = _validate_model(tmp_path, model, capsys)
    assert code == 2 and "lacks" in err
    assert "actuator force_x" in err and "sensor com_gyro" in err and "site tail_h_cp" in err
    f = tmp_path / "mj.yaml"
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 2
    assert main(["trim", str(f)]) == 2
    assert "lacks" in capsys.readouterr().err and _files(out) == []
    # without tail aerodynamics the tail's sites are not needed
    f.write_text(f.read_text().replace("mujoco: {model:",
                                       "mujoco: {aero: {tail: false}, model:"))
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert "tail_h_cp" not in err and "force_x" in err


# ---------------------------------------------------------------------------- 6. provenance


def test_from_manifest_verifies_version_scenario_and_file_hashes(tmp_path: Path,
                                                                 capsys) -> None:
    model = _model(tmp_path)
    f = tmp_path / "mj.yaml"
    f.write_text(BASE.replace("duration_s: 1.0", "duration_s: 0.05")
                 + f"plant: {{kind: mujoco, mujoco: {{model: {model}}}}}\n")
    first = _out(tmp_path, "first")
    assert main(["run", str(f), "--out", str(first), "--quiet", "--no-record"]) == 0
    manifest = first / "t-mujoco-ladrc_mpc.manifest.json"
    data = json.loads(manifest.read_text())
    assert str(model) in data["flown_file_sha256"] and str(model) in data["file_sha256"]

    def refly(path: Path, *extra: str) -> int:
        out = tmp_path / f"o{len(list(tmp_path.iterdir()))}"
        out.mkdir()
        code = main(["run", "--from-manifest", str(path), "--out", str(out), "--quiet",
                     "--no-record", *extra])
        assert code != 2 or _files(out) == []
        return code

    assert refly(manifest) == 0
    model.write_text(model.read_text() + "\n<!-- edited -->\n")
    assert refly(manifest) == 2
    err = capsys.readouterr().err
    assert "file_sha256" in err and "m.xml" in err and "has changed" in err
    assert "--ignore-hashes" in err
    assert refly(manifest, "--ignore-hashes") == 0
    data = json.loads(manifest.read_text())
    edited = tmp_path / "edited.json"
    data["scenario_resolved"]["duration_s"] = 0.03
    edited.write_text(json.dumps(data))
    assert refly(edited) == 2
    assert "scenario_resolved" in capsys.readouterr().err
    data["manifest_version"] = 99
    edited.write_text(json.dumps(data))
    assert refly(edited) == 2
    assert "manifest_version: expected 1" in capsys.readouterr().err


def _small_sweep(tmp_path: Path, samples: int = 3) -> Path:
    (tmp_path / "s.yaml").write_text(BASE.replace("duration_s: 1.0", "duration_s: 0.3"))
    sweep = tmp_path / "study.yaml"
    sweep.write_text(f"scenario: s.yaml\nsamples: {samples}\nseed: 5\nparameters:\n"
                     "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n")
    return sweep


def test_a_damaged_journal_is_named_by_line_and_repaired_by_reflying(tmp_path: Path,
                                                                     capsys) -> None:
    sweep = _small_sweep(tmp_path)
    out = _out(tmp_path)
    args = ["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet"]
    assert main(args) == 0
    csv = (out / "study.csv").read_bytes()
    journal = out / "study.rows.jsonl"
    lines = journal.read_text().splitlines()
    entry = json.loads(lines[2])
    entry["row"]["position_rmse_m"] = 0.0  # hand-edited: looks like a perfect sample
    lines[2] = json.dumps(entry)
    lines[3] = lines[3][:30] + "}"  # bad JSON in the middle
    journal.write_text("\n".join(lines) + "\n")
    assert main([*args, "--resume"]) == 2
    err = capsys.readouterr().err
    assert "line 3: checksum does not match" in err and "line 4: not a journal row" in err
    assert "--repair" in err
    assert main([*args, "--resume", "--repair"]) == 0
    assert (out / "study.csv").read_bytes() == csv  # the damaged samples flew again
    study = load_sweep(sweep)
    again = run_sweep(study, out, workers=1, resume=True)
    assert again.timing["samples_flown"] == 0  # the repaired journal is whole
    assert main([*args[:-1], "--repair"]) == 2  # --repair without --resume


# ------------------------------------------------------------------ 8. loader edge cases


EDGE_REFUSED = {
    "deep nesting": ("controller: {params: " + "[" * 40 + "]" * 40 + "}\n",
                     "nesting deeper than 32"),
    "deep nesting, 10^5 brackets": ("x: " + "[" * 100000 + "]" * 100000 + "\n",
                                    "nesting deeper than 32"),
    "list key": ("? [a, b]\n: 1\n", "expected a key that is a string, got a list"),
    "number key": ("1: 2\n", "'1', which YAML reads as the int 1"),
    "boolean key": ("on: 2\n", "which YAML reads as the bool True"),
    "sexagesimal": ("seed: 1:30\n", "sexagesimal"),
    "sexagesimal float": ("duration_s: 1:30.5\n", "sexagesimal"),
    "octal": ("seed: 010\n", "leading zero is octal"),
    "float tag": ("seed: !!float 1\n", "YAML tags (tag:yaml.org,2002:float)"),
    "str tag": ("name: !!str 5\n", "YAML tags"),
    "local tag": ("name: !x 5\n", "YAML tags (!x)"),
    "python tag": ("name: !!python/object:os.system ls\n", "YAML tags"),
    "merge key": ("controller: {<<: {kind: pid}}\n", "merge keys (<<)"),
    "alias": ("a: &x 1\nb: *x\n", "aliases"),
    "non-ASCII digits": ("seed: ١٢\n", "seed: expected a whole number"),
    "quoted non-ASCII digits": ("duration_s: '١'\n", "duration_s: expected a finite number"),
    "quoted underscores": ("duration_s: '1_0'\n", "got the string '1_0'"),
    "quoted nan": ("duration_s: 'nan'\n", "got the string 'nan'"),
    "control bytes": ("name: \x00\x07\n", "not valid scenario YAML"),
}


def _with(text: str) -> str:
    """BASE with `text`'s top-level keys replacing BASE's own."""
    keys = {line.split(":")[0] for line in text.splitlines() if ":" in line}
    kept = [line for line in BASE.splitlines() if line.split(":")[0] not in keys]
    return "\n".join(kept) + "\n" + text


@pytest.mark.parametrize("case", list(EDGE_REFUSED))
def test_loader_edge_cases_are_refused_with_a_named_message(tmp_path: Path, capsys,
                                                            case: str) -> None:
    text, words = EDGE_REFUSED[case]
    f = tmp_path / "e.yaml"
    f.write_text(_with(text), encoding="utf-8")
    assert main(["validate", str(f)]) == 2
    err = capsys.readouterr().err
    assert words in err and "e.yaml" in err and "Traceback" not in err, err


@pytest.mark.parametrize("text, key, value", [
    ("duration_s: '2.5'\n", "duration_s", 2.5),        # a quoted ASCII number is a number
    ("duration_s: 1e0\n", "duration_s", 1.0),          # YAML 1.1 leaves it a string
    ("seed: 0x10\n", "seed", 16),                       # explicit prefixes stay
    ("seed: 1_000\n", "seed", 1000),
    ("description: 2024-01-01\n", "description", "2024-01-01"),  # a date is its text
])
def test_loader_edge_cases_accepted_by_rule(tmp_path: Path, text: str, key: str,
                                            value: object) -> None:
    f = tmp_path / "e.yaml"
    f.write_text(_with(text))
    assert getattr(load_scenario(f), key) == value



def test_a_huge_height_field_is_refused_unless_limits_are_lifted(tmp_path: Path, capsys,
                                                                monkeypatch) -> None:
    """The grid limit holds by default and names its override; --no-limits lifts it (and
    only the size and cell limits: the regular-file rule stays)."""
    import xml.etree.ElementTree as ET

    from fwa_mj.plants.mujoco.model import check as model_check

    model = _model(tmp_path, '<hfield name="h" nrow="5000" ncol="5000" size="1 1 1 1"/>')
    code, err = _validate_model(tmp_path, model, capsys)
    assert code == 2 and "25000000 cells" in err and "--no-limits lifts this" in err
    monkeypatch.setenv(model_check.NO_LIMITS_ENV, "1")
    el = ET.fromstring('<hfield name="h" nrow="5000" ncol="5000"/>')
    assert model_check._grid_problem(el, has_file=False) is None  # the rule itself, lifted
    monkeypatch.delenv(model_check.NO_LIMITS_ENV)
    f = tmp_path / "mj.yaml"
    f.write_text(BASE + f"plant: {{kind: mujoco, mujoco: {{model: {model}}}}}\n")
    assert main(["run", str(f), "--no-limits", "--no-record", "--quiet", "--out",
                 str(_out(tmp_path)), "--set", "duration_s=0.02",
                 "--set", "evaluation_start_s=0"]) in (0, 3)


@pytest.mark.parametrize(("plant", "extra"), [
    ("reduced", "wind: {terms: [{kind: constant, value: [1.0e6, 0, 0]}]}"),
    ("reduced", "wind: {terms: [{kind: constant, value: [1.0e6, 0, 0]}], "
                "turbulence: {severity: severe}}"),
    ("mujoco", "wind: {terms: [{kind: constant, value: [400, 0, 0]}]}"),
])
def test_a_run_stopped_in_its_first_period_keeps_a_complete_set(tmp_path: Path, capsys,
                                                                 plant: str, extra: str) -> None:
    """A wind no aircraft survives stops the run in its first control period: the histories
    the recording draws have a row for every stored period (the unflown one NaN), and the
    run answers with its exit code and a complete set, never a traceback (a reduced run's
    wind history once had one row fewer, and the recorder's arrows raised IndexError)."""
    f = tmp_path / "s.yaml"
    f.write_text(BASE + f"plant: {{kind: {plant}}}\n{extra}\n")
    out = _out(tmp_path)
    assert main(["run", str(f), "--out", str(out), "--quiet"]) == 3
    stem = f"t-{plant}-ladrc_mpc"
    assert _files(out) == sorted(f"{stem}.{x}" for x in ("manifest.json", "metrics.json",
                                                          "rrd"))
    assert json.loads((out / f"{stem}.metrics.json").read_text())["status"] == "diverged"
    res = simulate(load_scenario(f))
    assert res.extra["wind_W"].shape == (res.n, 3)


def test_dryden_answers_any_airspeed() -> None:
    """The Dryden filters take the state's airspeed: a blown-up state gives a NaN gust (the
    plant then stops the run), an absurd but finite one a finite gust (the filters are
    discretised at AIRSPEED_CEILING_MPS), never an exception from the discretisation."""
    from fwa_mj.wind import AIRSPEED_CEILING_MPS, DrydenTurbulence

    tb = DrydenTurbulence(w20_mps=20.0, dt_s=0.01, rng=np.random.default_rng(0))
    for bad in (math.inf, -math.inf, math.nan):
        assert np.isnan(tb.step(3.0, bad)).all() and np.isnan(tb.step(bad, 5.0)).all()
    assert np.isfinite(tb.step(3.0, 1.0e9)).all()
    a = DrydenTurbulence(w20_mps=20.0, dt_s=0.01, rng=np.random.default_rng(1))
    b = DrydenTurbulence(w20_mps=20.0, dt_s=0.01, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(a.step(3.0, 1.0e9), b.step(3.0, AIRSPEED_CEILING_MPS))


@pytest.mark.parametrize("rate", ["1.0e-308", "5.0e-324"])
def test_a_position_rate_too_small_for_the_control_grid_is_refused(tmp_path: Path, capsys,
                                                                   rate: str) -> None:
    """A fix rate so small that 1 / (rate x period) is infinite is refused by name like any
    rate off the control grid (it raised OverflowError from round(inf); found by the
    recorded fuzz of tests/test_fuzz.py)."""
    f = tmp_path / "s.yaml"
    f.write_text(BASE + f"sensors: {{mocap: {{enabled: true, rate_hz: {rate}}}}}\n"
                 "estimator: {kind: kf}\n")
    assert main(["validate", str(f)]) == 2
    assert "sensors.mocap.rate_hz: expected a rate giving a whole number" in \
        capsys.readouterr().err


@pytest.mark.parametrize(("key", "value"), [
    ("control_period_s", 1e-308), ("control_period_s", 5e-324),
    ("reference.segment_s", 1e-308), ("reference.segment_s", 1e308),
    ("wind.turbulence.altitude_floor_m", 1e-308), ("wind.turbulence.altitude_floor_m", 1e308),
    ("wind.turbulence.airspeed_floor_mps", 5e-324)])
def test_extreme_values_found_by_the_boundary_fuzz_are_refused_by_name(
        tmp_path: Path, capsys, key: str, value: float) -> None:
    """Each of these once raised from validate or from the first period (OverflowError from
    round(inf), ZeroDivisionError in the waypoint reference's 1 / T^2 and in Dryden's scale
    lengths, LinAlgError from Dryden's discretisation); each is now a bound of its key."""
    f = tmp_path / "s.yaml"
    f.write_text("name: t\nduration_s: 1.0\nevaluation_start_s: 0.0\n"
                 "reference: {kind: waypoints, points_m: [[0, 0, 0], [0, 0, 1]]}\n"
                 "wind: {turbulence: {severity: moderate}}\n")
    assert main(["validate", str(f), "--set", f"{key}={value!r}"]) == 2
    assert f"{key}: expected a finite number" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # 1e308 squared
@pytest.mark.parametrize(("key", "value"), [
    ("disturbance.torque", [{"kind": "constant", "value": [0.0, 0.0, 1.0e9]}]),
    ("estimator.attitude.kp_radps", 1e308),
    ("sensors.mocap.sigma_m", 1e308)])
def test_extreme_but_valid_values_end_the_run_with_a_complete_set(
        tmp_path: Path, capsys, key: str, value: object) -> None:
    """Values inside their bounds that blow the flight up: a 1e9 rad/s^2 torque (the reduced
    plant's quaternion once divided by zero inside its compiled step), an absurd estimator
    gain or fix noise (their metrics once held NaN, which the strict metrics JSON refused):
    the run ends with its exit code and its metrics, NaN written as null."""
    import yaml

    d = yaml.safe_load((ROOT / "scenarios" / "paper_spiral_imu_mocap.yaml").read_text())
    d.update(duration_s=0.5, evaluation_start_s=0.0)
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(d))
    out = _out(tmp_path)
    code = main(["run", str(f), "--out", str(out), "--quiet", "--no-record",
                 "--set", f"{key}={json.dumps(value)}"])
    assert code in (0, 3)
    m = json.loads((out / "paper_spiral_imu_mocap-reduced-ladrc_mpc.metrics.json").read_text())
    assert m["status"] in ("completed", "diverged")
