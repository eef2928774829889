"""Rerun recordings (issue #4): what is written is what was flown, read back through Rerun.

Oracles: `rerun rrd verify` (shown to reject a file whose writer was killed, so its acceptance
means something); the recording read back through Rerun's own catalog server equals the
RunResult row for row; the posed bodies equal MuJoCo's own forward kinematics; the wing's
rotation relative to the fuselage equals the stroke schedule.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
import rerun as rr

from fwa_mj import cli, record
from fwa_mj.config import AircraftConfig
from fwa_mj.metrics import compute_metrics
from fwa_mj.record import geometry, writer
from fwa_mj.scenario import scenario_from_dict
from fwa_mj.sim import ExitStatus, RunResult, simulate

REPO_ROOT = Path(__file__).resolve().parent.parent
MODEL = REPO_ROOT / "models" / "ornithopter.xml"
SCENARIO: dict[str, Any] = {
    "name": "rec_test",
    "duration_s": 2.0,
    "evaluation_start_s": 0.5,
    "initial": {"position_m": [0.0, 1.0, 0.0]},
    "reference": {"kind": "helix", "radius_m": 1.0, "omega_radps": 0.5, "climb_mps": 0.25},
    "disturbance": {"force": [{"kind": "sinusoid", "amplitude": [0.3, 0.2, 0.1],
                               "frequency_hz": 0.5}]},
    "controller": {"kind": "ladrc_mpc", "mpc": {"Np": 50, "Nc": 10}},
}
NS = 1_000_000_000

EXPECTED_ENTITIES = {
    "/world", "/world/reference_path", "/world/flown_path", "/world/reference_point",
    "/world/aircraft_now", "/world/chase_camera",
    "/world/arrows/force", "/world/arrows/disturbance",
    "/plots/position/x", "/plots/position/y", "/plots/position/z", "/plots/position_error",
    "/plots/attitude/roll", "/plots/attitude/pitch", "/plots/attitude/yaw",
    "/plots/force/commanded", "/plots/force/limit", "/plots/moment/commanded",
    "/plots/moment/limit", "/plots/saturation",
    "/plots/eso/x", "/plots/eso/y", "/plots/eso/z",
    "/plots/mpc/solve_time_us", "/plots/mpc/iterations", "/plots/mpc/fallbacks",
    "/scenario", "/metrics",
}


def _scenario(**overrides: Any):  # type: ignore[no-untyped-def]
    return scenario_from_dict(SCENARIO, "rec_test.yaml", overrides)


def _verify(path: Path) -> subprocess.CompletedProcess[str]:
    # CI=1: no first-run analytics banner from the CLI
    return subprocess.run([*record.rerun_command(), "rrd", "verify", str(path)],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "CI": "1"})


class Readback:
    """A recording as Rerun serves it: its entity paths, the sim_time rows, the static row."""

    def __init__(self, path: Path):
        with rr.server.Server(host="127.0.0.1", datasets={"run": [str(path)]}) as srv:
            ds = srv.client().get_dataset("run")
            self.entities = {c.entity_path for c in ds.schema().component_columns()}
            self.rows = ds.reader(index="sim_time").to_arrow_table()
            self.static = ds.reader(index=None).to_arrow_table()
            ranges = ds.get_index_ranges().to_arrow_table()
        self.t_ns = np.array(self.rows.column("sim_time").cast("int64").to_pylist())
        self.range_ns = (ranges.column("sim_time:start").cast("int64")[0].as_py(),
                         ranges.column("sim_time:end").cast("int64")[0].as_py())

    def column(self, name: str) -> tuple[np.ndarray, list[Any]]:
        """(times in ns, values) of the rows where `name` has data."""
        vals = self.rows.column(name).to_pylist()
        keep = [i for i, v in enumerate(vals) if v is not None]
        return self.t_ns[keep], [vals[i] for i in keep]

    def text(self, entity: str) -> str:
        return str(self.static.column(f"{entity}:TextDocument:text")[0].as_py()[0])


@pytest.fixture(scope="module")
def run() -> RunResult:
    res = simulate(_scenario())
    assert res.status is ExitStatus.COMPLETED, res.reason
    return res


@pytest.fixture(scope="module")
def recorded(run: RunResult, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Readback]:
    path = tmp_path_factory.mktemp("rec") / "rec_test-reduced-ladrc_mpc.rrd"
    assert record.write_recording(run, compute_metrics(run), path) == path
    return path, Readback(path)


# ------------------------------------------------------------------------- (a) verify


def test_verify_rejects_a_file_whose_writer_was_killed(tmp_path: Path) -> None:
    """The oracle can fail: an .rrd whose writer died has no footer (docs/design.md §11)."""
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(f"""
        import os, signal, rerun as rr
        rec = rr.RecordingStream("fwa-mj", recording_id="killed")
        rec.save({str(path)!r})
        rec.log("x", rr.Scalars([1.0]))
        rec.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    subprocess.run([sys.executable, "-c", script], timeout=120, check=False)
    assert path.stat().st_size > 0
    assert _verify(path).returncode != 0


def test_recording_verifies_and_leaves_no_partial(recorded: tuple[Path, Readback]) -> None:
    path, _ = recorded
    out = _verify(path)
    assert out.returncode == 0, out.stderr
    assert not path.with_name(path.name + ".partial").exists()


# ------------------------------------------------------------------------ (b) readback


def test_every_entity_is_there(recorded: tuple[Path, Readback]) -> None:
    _, rb = recorded
    missing = EXPECTED_ENTITIES - rb.entities
    assert not missing, sorted(missing)
    assert "/world/arrows/wind" not in rb.entities  # the reduced plant has no wind
    for body in ("fuselage", "wing_left", "wing_right", "tail"):
        assert f"/world/aircraft/{body}" in rb.entities
        assert any(e.startswith(f"/world/aircraft/{body}/") for e in rb.entities), body


def test_time_range_is_the_runs(run: RunResult, recorded: tuple[Path, Readback]) -> None:
    _, rb = recorded
    assert rb.range_ns == (0, round(run.t[-1] * NS))
    t, _ = rb.column("/plots/position/x:Scalars:scalars")
    np.testing.assert_array_equal(t, np.round(run.t * NS).astype(np.int64))  # control rate


def test_logged_series_equal_the_run(run: RunResult, recorded: tuple[Path, Readback]) -> None:
    _, rb = recorded
    ks = [0, 1, 57, run.n // 2, run.n - 1]
    for i, a in enumerate("xyz"):
        t, vals = rb.column(f"/plots/position/{a}:Scalars:scalars")
        for k in ks:
            j = int(np.searchsorted(t, round(run.t[k] * NS)))
            assert vals[j] == [run.p_W[k, i], run.p_ref[k, i]]  # float64, bit for bit
    t, vals = rb.column("/plots/eso/z:Scalars:scalars")
    k = run.n // 3
    j = int(np.searchsorted(t, round(run.t[k] * NS)))
    assert vals[j] == [run.telemetry["eso_z"][k, 2, 2], run.disturbance_true[k, 2]]
    _, vals = rb.column("/plots/attitude/yaw:Scalars:scalars")
    assert vals[-1] == pytest.approx([math.degrees(run.euler[-1, 2]),
                                      math.degrees(run.euler_ref[-1, 2])], rel=1e-12)


def test_poses_equal_the_run_at_the_pose_rate(run: RunResult,
                                              recorded: tuple[Path, Readback]) -> None:
    _, rb = recorded
    t, trans = rb.column("/world/aircraft/fuselage:Transform3D:translation")
    _, quat = rb.column("/world/aircraft/fuselage:Transform3D:quaternion")
    rows = np.round(t / (run.scenario.control_period_s * NS)).astype(int)
    np.testing.assert_array_equal(t, np.round(run.t[rows] * NS))  # on control instants
    gaps = np.diff(t) / NS
    assert gaps.max() <= 1 / record.DEFAULT_POSE_RATE_HZ + run.scenario.control_period_s / 2
    assert t.size == pytest.approx(run.t[-1] * record.DEFAULT_POSE_RATE_HZ, abs=2)
    np.testing.assert_allclose(np.array(trans)[:, 0], run.p_W[rows], atol=1e-6)  # float32
    xyzw = np.array(quat)[:, 0]
    np.testing.assert_allclose(xyzw[:, 3:], run.q_WB[rows, :1], atol=1e-6)  # w last
    np.testing.assert_allclose(xyzw[:, :3], run.q_WB[rows, 1:], atol=1e-6)


def test_wings_flap_with_the_schedule(run: RunResult, recorded: tuple[Path, Readback]) -> None:
    """Reduced plant: the wing's rotation relative to the fuselage is the stroke angle."""
    _, rb = recorded
    t, q_f = rb.column("/world/aircraft/fuselage:Transform3D:quaternion")
    _, q_w = rb.column("/world/aircraft/wing_left:Transform3D:quaternion")
    qf, qw = np.array(q_f)[:, 0].astype(float), np.array(q_w)[:, 0].astype(float)
    cos_half = np.abs(np.sum(qf * qw, axis=1))  # |<q_f, q_w>| = cos(relative angle / 2)
    angle = 2 * np.arccos(np.clip(cos_half, -1, 1))
    fl = run.scenario.plant.mujoco.flapping  # phi_w = A sin(2 pi f t) + bias, docs/design.md §9
    f_hz = run.scenario.aircraft.flap_frequency_hz
    phi = np.radians(fl.amplitude_deg) * np.sin(2 * np.pi * f_hz * t / NS) + np.radians(fl.bias_deg)
    np.testing.assert_allclose(angle, np.abs(phi), atol=2e-3)
    assert np.ptp(phi) > math.radians(50)  # a 30 deg amplitude: the flapping shows


def test_mujoco_plant_bodies_are_posed_by_the_plant(tmp_path: Path) -> None:
    """On the MuJoCo plant the bodies carry the plant's own poses (flapping and feathering
    as simulated), not the schedule."""
    pytest.importorskip("fwa_mj.plants.mujoco.plant")
    if not MODEL.is_file():
        pytest.skip("models/ornithopter.xml not written yet")
    res = simulate(_scenario(**{"plant.kind": "mujoco", "duration_s": 1.0}))
    if "body_poses" not in res.extra:
        pytest.skip("this MuJoCo plant keeps no body poses")
    path = record.write_recording(res, compute_metrics(res), tmp_path / "mj.rrd")
    rb = Readback(path)
    for body, given in res.extra["body_poses"].items():
        t, trans = rb.column(f"/world/aircraft/{body}:Transform3D:translation")
        _, quat = rb.column(f"/world/aircraft/{body}:Transform3D:quaternion")
        rows = np.round(t / (res.scenario.control_period_s * NS)).astype(int)
        np.testing.assert_allclose(np.array(trans)[:, 0], given[rows, :3], atol=1e-6)
        np.testing.assert_allclose(np.array(quat)[:, 0],
                                   np.c_[given[rows, 4:7], given[rows, 3]], atol=1e-6)


def test_documents_hold_the_scenario_and_the_metrics(run: RunResult,
                                                     recorded: tuple[Path, Readback]) -> None:
    _, rb = recorded
    assert "name: rec_test" in rb.text("/scenario")
    assert "omega_radps: 0.5" in rb.text("/scenario")
    m = compute_metrics(run)
    doc = rb.text("/metrics")
    assert doc.startswith("# completed")
    assert f'"position_rmse_m": {{\n    "x": {m["position_rmse_m"]["x"]!r}' in doc


def test_recording_id_is_derived_from_the_run(run: RunResult) -> None:
    assert record.recording_id(run) == record.recording_id(run)
    other = simulate(_scenario(seed=1, duration_s=0.6))
    assert record.recording_id(other) != record.recording_id(run)


def test_pid_run_has_no_mpc_or_leso_series(tmp_path: Path) -> None:
    res = simulate(_scenario(**{"controller.kind": "pid", "duration_s": 1.0}))
    path = record.write_recording(res, compute_metrics(res), tmp_path / "pid.rrd")
    rb = Readback(path)
    assert not any(e.startswith(("/plots/mpc", "/plots/eso")) for e in rb.entities)
    assert "/plots/position/x" in rb.entities


# ------------------------------------------------------------------ (c) interruptions


def test_ctrl_c_while_writing_keeps_a_verifiable_truncated_recording(
        run: RunResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def interrupted(self: Any, model: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(writer.Writer, "poses", interrupted)
    path = tmp_path / "cut.rrd"
    with pytest.raises(KeyboardInterrupt):
        record.write_recording(run, compute_metrics(run), path)
    assert not path.with_name(path.name + ".partial").exists()
    out = _verify(path)
    assert out.returncode == 0, out.stderr
    rb = Readback(path)
    assert "/plots/position/x" in rb.entities  # written before the interrupt
    assert "/world/aircraft/fuselage/capsules" in rb.entities
    assert "/world/arrows/force" not in rb.entities  # never reached
    assert "recording truncated" in rb.text("/metrics")


@pytest.mark.parametrize("delay_s", [0.01, 0.25])
def test_real_sigint_while_writing_leaves_a_verifiable_file(tmp_path: Path,
                                                            delay_s: float) -> None:
    """A real Ctrl-C, early (while the stream is being opened) or later (while it is being
    filled): whenever it lands, the final name holds a verifiable recording, no .partial."""
    path = tmp_path / "sigint.rrd"
    script = textwrap.dedent(f"""
        from fwa_mj import record
        from fwa_mj.metrics import compute_metrics
        from fwa_mj.scenario import scenario_from_dict
        from fwa_mj.sim import simulate
        res = simulate(scenario_from_dict({SCENARIO!r}, "rec_test.yaml"))
        metrics = compute_metrics(res)
        print("writing", flush=True)
        record.write_recording(res, metrics, {str(path)!r})
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=REPO_ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode in (0, -signal.SIGINT), err  # finished first, or interrupted
    assert not path.with_name(path.name + ".partial").exists()
    out = _verify(path)
    assert out.returncode == 0, out.stderr


def test_other_errors_leave_no_file(run: RunResult, tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(self: Any) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(writer.Writer, "plots", broken)
    path = tmp_path / "broken.rrd"
    with pytest.raises(RuntimeError):
        record.write_recording(run, compute_metrics(run), path)
    assert list(tmp_path.iterdir()) == []


def test_killed_writer_never_leaves_a_broken_file_under_the_final_name(tmp_path: Path) -> None:
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(f"""
        import os, signal
        from fwa_mj import record
        from fwa_mj.metrics import compute_metrics
        from fwa_mj.record import writer
        from fwa_mj.scenario import scenario_from_dict
        from fwa_mj.sim import simulate
        sc = scenario_from_dict({SCENARIO!r}, "rec_test.yaml", {{"duration_s": 0.6}})
        res = simulate(sc)
        writer.Writer.poses = lambda self, model: os.kill(os.getpid(), signal.SIGKILL)
        record.write_recording(res, compute_metrics(res), {str(path)!r})
    """)
    proc = subprocess.run([sys.executable, "-c", script], timeout=300, cwd=REPO_ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == -9, proc.stderr
    assert not path.exists()
    partial = path.with_name(path.name + ".partial")
    assert partial.exists() and _verify(partial).returncode != 0


def test_interrupted_run_records_what_was_flown(tmp_path: Path) -> None:
    calls = {"n": 0}

    def stop() -> bool:
        calls["n"] += 1
        return calls["n"] > 80

    res = simulate(_scenario(), stop=stop)
    assert res.status is ExitStatus.INTERRUPTED and res.n == 80
    path = record.write_recording(res, compute_metrics(res), tmp_path / "stopped.rrd")
    assert _verify(path).returncode == 0
    rb = Readback(path)
    assert rb.range_ns == (0, round(res.t[-1] * NS))
    assert rb.text("/metrics").startswith("# interrupted")


# ------------------------------------------------------------------------- geometry


def _mj_poses(m: Any, root: str, p: np.ndarray, q: np.ndarray,
              flap: dict[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    d = mujoco.MjData(m)
    adr = m.jnt_qposadr[m.body(root).jntadr[0]]
    d.qpos[adr:adr + 3], d.qpos[adr + 3:adr + 7] = p, q
    for joint, value in flap.items():
        d.qpos[m.jnt_qposadr[m.joint(joint).id]] = value
    mujoco.mj_kinematics(m, d)
    return {m.body(i).name: (d.xpos[i].copy(), d.xquat[i].copy()) for i in range(1, m.nbody)}


@pytest.mark.parametrize("source", ["model", "builtin"])
def test_posed_bodies_equal_mujoco_forward_kinematics(source: str) -> None:
    """Reference implementation: the vectorised posing against mj_kinematics of the same MJCF
    with the free joint at the aircraft's pose and each flapping hinge at its angle."""
    if source == "model":
        if not MODEL.is_file():
            pytest.skip("models/ornithopter.xml not written yet")
        m = mujoco.MjModel.from_xml_path(str(MODEL))
        am = record.load_aircraft_model(MODEL, AircraftConfig())
    else:
        m = mujoco.MjModel.from_xml_string(record.builtin_mjcf(AircraftConfig()))
        am = record.load_aircraft_model(None, AircraftConfig())
    assert len(am.hinges) == 2  # the two stroke hinges; feathering hinges are not among them
    rng = np.random.default_rng(7)
    n = 5
    p = rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    phi = rng.uniform(-0.6, 0.6, n)
    pos, quat = record.aircraft_poses(am, p, q, phi)
    for k in range(n):
        ref = _mj_poses(m, am.root, p[k], q[k], {h.joint: phi[k] / h.gear for h in am.hinges})
        for b, name in enumerate(am.bodies):
            np.testing.assert_allclose(pos[k, b], ref[name][0], atol=1e-12)
            sign = np.sign(quat[k, b] @ ref[name][1])  # q and -q are one rotation
            np.testing.assert_allclose(sign * quat[k, b], ref[name][1], atol=1e-12)


def test_geoms_are_read_in_their_body_frames() -> None:
    xml = """
    <mujoco>
      <asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset>
      <worldbody>
        <geom type="plane" size="1 1 0.1"/>
        <body name="hull" pos="1 2 3">
          <freejoint/>
          <geom type="capsule" fromto="0 0 0  0.4 0 0" size="0.05"/>
          <geom type="box" pos="0 0 0.1" size="0.1 0.2 0.3" rgba="1 0 0 1"/>
          <geom type="sphere" size="0.07"/>
          <geom type="box" size="1 1 1" group="3"/>
          <geom type="box" size="1 1 1" rgba="0 0 0 0"/>
          <geom type="mesh" mesh="tet" pos="0 0 1"/>
          <body name="flap" pos="0 0.1 0"><joint type="hinge" axis="1 0 0"/>
            <geom type="cylinder" size="0.01 0.2" pos="0 0.2 0"/></body>
        </body>
      </worldbody>
    </mujoco>"""
    am = geometry.aircraft_from_mjmodel(mujoco.MjModel.from_xml_string(xml), "inline")
    assert am.bodies == ("hull", "flap")
    hull = am.geoms["hull"]
    (base, q, length, radius, _), = hull.capsules
    # Rerun draws a capsule from its base along local +z: the base is one fromto end
    tip = base + geometry.qrot(q, np.array([0.0, 0.0, length]))
    ends = sorted([tuple(np.round(base, 12)), tuple(np.round(tip, 12))])
    assert ends == [(0.0, 0.0, 0.0), (0.4, 0.0, 0.0)] and radius == 0.05
    assert len(hull.boxes) == 1  # the group-3 and the transparent boxes are left out
    np.testing.assert_allclose(hull.boxes[0][2], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(hull.ellipsoids[0][2], [0.07] * 3)
    (verts, faces, _), = hull.meshes
    assert faces.shape == (4, 3)
    # MuJoCo re-centres a mesh on its centroid and moves the geom to match: in the body
    # frame the vertices are the authored ones, shifted by the geom's pos
    authored = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) + [0, 0, 1]
    dist = np.linalg.norm(verts[:, None, :] - authored[None, :, :], axis=2)
    assert dist.min(axis=0).max() < 1e-6 and dist.min(axis=1).max() < 1e-6  # float32 mesh
    np.testing.assert_allclose(am.rel_p[1], [0.0, 0.1, 0.0])
    assert [h.depth for h in am.hinges] == [1]
    assert am.geoms["flap"].cylinders[0][2] == pytest.approx(0.4)


def test_missing_model_falls_back_to_builtin_shapes(tmp_path: Path) -> None:
    am = record.load_aircraft_model(tmp_path / "nope.xml", AircraftConfig())
    assert "does not exist" in am.source
    assert am.bodies[0] == "fuselage" and {"left_wing", "right_wing", "tail"} <= set(am.bodies)
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body>")
    assert "did not load" in record.load_aircraft_model(broken, AircraftConfig()).source


# ------------------------------------------------------------------------------ view


def test_view_missing_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["view", str(tmp_path / "none.rrd")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_view_without_display_says_how_to_open(recorded: tuple[Path, Readback],
                                               monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    path, _ = recorded
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)

    def no_spawn(*args: Any, **kwargs: Any) -> int:
        raise AssertionError("no viewer may be started without a display")

    monkeypatch.setattr(subprocess, "call", no_spawn)
    assert cli.main(["view", str(path)]) == 1
    err = capsys.readouterr().err
    assert f"rerun {path}" in err and f"rerun --web-viewer {path}" in err


@pytest.mark.parametrize("viewer", ["/nonexistent/rerun", "/bin/false"])
def test_view_when_the_viewer_fails_says_how_to_open(recorded: tuple[Path, Readback],
                                                     viewer: str,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    path, _ = recorded
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setenv("RERUN_CLI_PATH", viewer)
    assert cli.main(["view", str(path)]) == 1
    assert f"rerun --web-viewer {path}" in capsys.readouterr().err


@pytest.mark.slow
def test_flapping_recording_has_the_actuators_and_poses_the_tail_surfaces(
        tmp_path: Path) -> None:
    """Flapping mode (docs/design.md §12): the Actuators tab's series are each actuator's
    command and achieved state (angles in degrees), the residual and the wing power; the
    elevator and rudder are drawn as bodies of their own, turned about their hinges by the
    plant's hinge angles, and the wings' stroke follows the drive's changing amplitude."""
    from fwa_mj.rotations import quat_to_rotmat
    from fwa_mj.scenario import load_scenario

    res = simulate(load_scenario("flapping_cruise", {  # the allocator's flight: a residual
        "duration_s": 1.5, "evaluation_start_s": 0.5, "controller.kind": "ladrc_mpc"}))
    act = res.extra["actuators"]
    path = record.write_recording(res, compute_metrics(res), tmp_path / "flap.rrd",
                                  active_tab="Actuators")
    assert _verify(path).returncode == 0
    rb = Readback(path)
    for name in act["names"]:
        assert f"/plots/actuators/{name}" in rb.entities
    assert {"/plots/residual/force", "/plots/residual/moment", "/plots/wing_power",
            "/world/aircraft/elevator", "/world/aircraft/rudder"} <= rb.entities
    t, vals = rb.column("/plots/actuators/elevator:Scalars:scalars")
    rows = np.round(t / (res.scenario.control_period_s * NS)).astype(int)
    np.testing.assert_allclose(np.array(vals), np.degrees(
        np.c_[act["command"][rows, 3], act["achieved"][rows, 3]]), atol=1e-9)
    # the drawn elevator's rotation relative to the tail is its hinge angle (axis -y) at t_k,
    # the hinge angle the plant reached at the end of period k - 1
    t, quat = rb.column("/world/aircraft/elevator:Transform3D:quaternion")
    rows = np.round(t / (res.scenario.control_period_s * NS)).astype(int)
    tail = res.extra["body_poses"]["tail"]
    angles = []
    for k, q in zip(rows, quat, strict=True):
        if k == 0:
            continue
        x, y, z, w = q[0]
        rel = quat_to_rotmat(tail[k, 3:7]).T @ quat_to_rotmat(np.array([w, x, y, z]))
        angles.append((math.atan2(-rel[0, 2], rel[0, 0]), res.extra["tail_angles"][k - 1, 0]))
    a = np.array(angles)
    np.testing.assert_allclose(a[:, 0], a[:, 1], atol=1e-6)
    assert np.ptp(a[:, 1]) > math.radians(10)  # the surface really moves
    # the drawn wing strokes as far as the drive's amplitude: the flap angle's peaks
    flap = res.extra["wing_angles"]["flap_left"]
    amp = act["achieved"][:, 1]
    assert np.ptp(amp[np.isfinite(amp)]) > math.radians(5)  # the amplitude changes
    bias = math.radians(res.scenario.plant.mujoco.flapping.bias_deg)
    assert np.max(np.abs(flap - bias)) <= np.nanmax(amp) * 1.1
