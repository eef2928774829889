"""Numbers nobody checked (issue #25 class 7): every number a command line takes goes through a
checked type, and a controller's telemetry in a channel the rig reads by name must have the
shape its declaring component gives it; a wrong one ends the run as invalid (exit 2) with what
flew kept, as a wrong-shaped command does."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from fwa_mj.cli import build_parser, main

YAML = """\
name: t
duration_s: 0.3
evaluation_start_s: 0.0
reference: {kind: step, target_m: [0, 0, 0]}
"""


def test_no_command_line_number_is_read_by_a_bare_float_or_int(monkeypatch) -> None:
    # float('inf'), float('nan'), float('1e300') and int('-5') all parse: a bare type
    # checks nothing; every number needs a checked type (a range, finiteness). Every
    # argument of every command (the built-ins' and the components') is seen as it is added.
    added: list[tuple[str, object]] = []
    real = argparse.ArgumentParser.add_argument

    def spy(self: argparse.ArgumentParser, *names: str, **kw: object) -> argparse.Action:
        added.append((f"{self.prog} {'/'.join(names)}", kw.get("type")))
        return real(self, *names, **kw)

    monkeypatch.setattr(argparse.ArgumentParser, "add_argument", spy)
    build_parser()
    assert any("trim --speed" in name for name, _ in added)  # the components' too
    assert [name for name, kind in added if kind in (float, int)] == []


@pytest.mark.parametrize("speed", ["inf", "-inf", "nan", "1e300", "-5", "0", "41", "fast"])
def test_trim_refuses_a_speed_it_cannot_fly(speed: str, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["trim", "mujoco_hover", f"--speed={speed}"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--speed" in err and "expected an airspeed in m/s > 0 and <= 40" in err
    if speed == "0":
        return  # a --sweep point of 0 is hover, a speed like any other
    with pytest.raises(SystemExit):
        main(["trim", "mujoco_hover", f"--sweep=1,{speed}"])
    err = capsys.readouterr().err
    assert "--sweep" in err and "expected an airspeed in m/s >= 0 and <= 40" in err


_TELEMETRY = """\
import numpy as np
from fwa_mj.control.base import Command

class C:
    def __init__(self, params, ctx):
        self.w = ctx.mass_kg * ctx.gravity_mps2
        self.tel = params["telemetry"]
    def reset(self, m):
        pass
    def update(self, t, m, r):
        tel = {k: np.asarray(v) for k, v in self.tel.items()}
        return Command(F_B=np.array([0.0, 0.0, self.w]), M_B=np.zeros(3), telemetry=tel)
"""


@pytest.mark.parametrize(("telemetry", "channel"), [
    ({"eso_z": [0.0, 0.0, 0.0]}, "eso_z"),           # the LESO states are (3, 3)
    ({"mpc_solve_s": [1e-4, 2e-4]}, "mpc_solve_s"),  # a scalar per period
])
def test_telemetry_of_the_wrong_shape_in_a_channel_the_rig_reads_is_refused(
        tmp_path: Path, capsys, telemetry: dict, channel: str) -> None:
    (tmp_path / "ctl.py").write_text(_TELEMETRY)
    f = tmp_path / "s.yaml"
    f.write_text(YAML + "controller: {kind: custom, entry: 'ctl.py:C', params: {telemetry: "
                 + json.dumps(telemetry) + "}}\n")
    out = tmp_path / "out"
    out.mkdir()
    code = main(["run", str(f), "--out", str(out), "--quiet", "--allow-code"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert f"telemetry {channel!r}" in err and "as the controller 'ladrc_mpc' declares" in err
    metrics = json.loads((out / "t-reduced-custom.metrics.json").read_text())
    assert metrics["status"] == "invalid" and channel in metrics["reason"]
    assert sorted(p.name for p in out.iterdir()) == [  # the flight's results, all kept
        "t-reduced-custom.histories.parquet", "t-reduced-custom.manifest.json",
        "t-reduced-custom.metrics.json", "t-reduced-custom.rrd"]


def test_telemetry_in_its_declared_shape_is_kept(tmp_path: Path) -> None:
    from fwa_mj.scenario import load_scenario
    from fwa_mj.sim import ExitStatus, simulate

    (tmp_path / "ctl.py").write_text(_TELEMETRY)
    f = tmp_path / "s.yaml"
    f.write_text(YAML + "controller: {kind: custom, entry: 'ctl.py:C', params: {telemetry: "
                 "{eso_z: [[0, 0, 1], [0, 0, 2], [0, 0, 3]], mine: [1, 2]}}}\n")
    res = simulate(load_scenario(f))
    assert res.status is ExitStatus.COMPLETED
    assert res.telemetry["eso_z"].shape == (res.n, 3, 3) and res.telemetry["eso_z"][0, 2, 2] == 3
    assert res.telemetry["mine"].shape == (res.n, 2)  # a channel nobody reads: its own shape


def _declared_channels() -> list[tuple[str, tuple[int, ...], str]]:
    from fwa_mj.registry import declared_telemetry

    return sorted((name, ch.shape, ch.dtype) for name, (_, ch) in declared_telemetry().items())


@pytest.mark.parametrize(("channel", "shape", "dtype"), _declared_channels())
def test_any_declared_channel_sent_alone_in_its_shape_is_recorded_and_measured(
        tmp_path: Path, capsys, channel: str, shape: tuple[int, ...], dtype: str) -> None:
    # what reads a channel by name must not assume the channels its declaring controller
    # sends beside it (the recording read mpc_iterations whenever mpc_solve_s was there: a
    # KeyError after the flight, a traceback, exit 1 and nothing written)
    value = {"float": 1e-4, "int": 1, "bool": True}[dtype]
    (tmp_path / "ctl.py").write_text(_TELEMETRY)
    f = tmp_path / "s.yaml"
    f.write_text(YAML + "controller: {kind: custom, entry: 'ctl.py:C', params: {telemetry: "
                 + json.dumps({channel: np.full(shape, value).tolist()}) + "}}\n")
    out = tmp_path / "out"
    out.mkdir()
    code = main(["run", str(f), "--out", str(out), "--quiet", "--allow-code"])
    err = capsys.readouterr().err
    assert code == 0 and "Traceback" not in err, err
    assert sorted(p.name for p in out.iterdir()) == [
        "t-reduced-custom.histories.parquet", "t-reduced-custom.manifest.json",
        "t-reduced-custom.metrics.json", "t-reduced-custom.rrd"]
