"""Every wait explained (fwa_mj/waits.py): a wait says what it is, how far it has come and the
time left at the rate so far; the wrench map's build counts the physics steps the wind tunnel
would take, known before the first; the flight's time left leaves the waits before it
out."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest

from fwa_mj import waits
from fwa_mj.waits import Wait, WaitStatus

ROOT = Path(__file__).resolve().parent.parent


def test_the_time_left_is_the_rate_so_far_times_the_work_left() -> None:
    s = WaitStatus("x", done=30, total=120, unit="steps", elapsed_s=6.0)
    assert s.left_s() == pytest.approx(18.0)  # 0.2 s a step, 90 steps left
    assert s.line() == "x: 25 % of 120 steps, 6 s, 18 s left"
    assert WaitStatus("x", 0, 120, "steps", 1.0).left_s() is None  # no rate yet
    assert WaitStatus("x", 0, 0, "", 4.0, expected_s=23.0).left_s() == pytest.approx(19.0)
    assert WaitStatus("x", 0, 0, "", 30.0, expected_s=23.0).left_s() == 0.0
    assert WaitStatus("x", 5, 9, "", 2.0, finished=True).line() == "x: done in 2.0 s"


def test_a_wait_tells_its_start_progress_and_end_and_nested_waits_count_once() -> None:
    seen: list[WaitStatus] = []
    before = waits.waited_s()
    with waits.listening(seen.append):
        with Wait("outer", 4, "units") as w:
            with Wait("inner", 1, "unit"):
                time.sleep(0.05)
            for _ in range(4):
                time.sleep(0.08)
                w.advance()
    outer = [s for s in seen if s.what == "outer"]
    assert outer[0].done == 0 and not outer[0].finished  # the start: says what it is
    assert outer[-1].finished and outer[-1].done == 4
    assert any(0 < s.done < 4 for s in outer)  # progress in between (every TELL_EVERY_S)
    waited = waits.waited_s() - before
    assert outer[-1].elapsed_s <= waited < outer[-1].elapsed_s + 0.02  # inner not twice


def test_a_wait_that_raises_says_nothing_more() -> None:
    seen: list[WaitStatus] = []
    with waits.listening(seen.append), pytest.raises(RuntimeError), Wait("w", 2, "u"):
        raise RuntimeError("unstable")
    assert [s.finished for s in seen] == [False]


def test_the_map_build_counts_the_physics_steps_the_tunnel_takes() -> None:
    from fwa_mj.plants.mujoco.analysis.tunnel import WindTunnel, _tasks, build_wrench_map, map_grids
    from fwa_mj.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "flapping_cruise.yaml", {
        "plant.mujoco.allocation.airspeed_points": 2,
        "plant.mujoco.allocation.frequency_points": 2,
        "plant.mujoco.allocation.amplitude_points": 2,
        "plant.mujoco.allocation.deflection_points": 3})
    tunnel = WindTunnel(sc)
    steps = sum(x.steps for x in _tasks(map_grids(sc), tunnel.plant.timestep_s,
                                        tunnel.act.nominal()))
    seen: list[WaitStatus] = []
    with waits.listening(seen.append):
        wmap = build_wrench_map(sc, workers=1)
    ours = [s for s in seen if "wrench map" in s.what]
    assert ours[-1].finished
    assert ours[-1].done == ours[-1].total == steps  # every task's steps counted, no more
    assert ours[0].total == steps  # known before the first step: an honest ETA
    assert wmap.build_s >= ours[-1].elapsed_s > 0
    assert np.all(np.isfinite(wmap.wing_left))


def test_the_flights_time_left_leaves_the_waits_before_it_out(
        capsys: pytest.CaptureFixture[str]) -> None:
    from fwa_mj.cli.common import Progress

    p = Progress("flight", enabled=True)
    with Wait("map", 1, "step") as w:
        time.sleep(0.6)
        w.advance()
    time.sleep(0.1)  # the flight: 1 of 10 simulated seconds in about 0.1 s of wall time
    p(1.0, 10.0)
    p.done()
    left = float(re.search(r"([\d.]+) s left", capsys.readouterr().err).group(1))
    assert 0.5 < left < 3.0  # about 9 x 0.1 s; with the wait counted it would be over 6 s


def test_run_says_the_map_build_before_its_flight(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from fwa_mj import cli

    sets = ["duration_s=0.4", "evaluation_start_s=0.2",
            f"plant.mujoco.allocation.cache_dir={tmp_path / 'maps'}",
            "plant.mujoco.allocation.airspeed_points=2",
            "plant.mujoco.allocation.frequency_points=2",
            "plant.mujoco.allocation.amplitude_points=2",
            "plant.mujoco.allocation.deflection_points=3"]
    args = ["run", str(ROOT / "scenarios" / "flapping_cruise.yaml"), "--no-record",
            "--out", str(tmp_path), "--force"]
    for kv in sets:
        args += ["--set", kv]
    assert cli.main(args) == 0
    err = capsys.readouterr().err.splitlines()
    said = [line for line in err if "flapping wrench map" in line]
    head = r"fwa-mj: building the flapping wrench map \(once per aircraft; \d+ held beats, " \
           r"\d+ process(es)?\): "
    assert re.match(head + "0 % of ", said[0]) and said[0].endswith(" tunnel steps, 0 s")
    assert re.fullmatch(head + r"done in [\d.]+ s", said[-1]) and len(said) == 2  # no terminal
    assert cli.main(args) == 0  # the map cached: no wait, nothing said
    assert "wrench map" not in capsys.readouterr().err
