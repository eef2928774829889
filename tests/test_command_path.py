"""The command path (docs/design.md, "Components"): a controller declares what it outputs, a
plant what it takes, the loader refuses a mismatch before anything flies, and an actuator
output reaches the plant's actuators as the controller asked (clipped, counted, delayed,
invalid when it is not numbers of the declared shape). First on a toy plant registered here,
whose arithmetic is exact; then on the MuJoCo plant's flapping mode."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import make_scenario

from fwa_mj import compute_metrics, simulate
from fwa_mj.cli import main
from fwa_mj.control.base import (
    Actuator,
    ActuatorSet,
    Command,
    ControllerContext,
    Measurement,
    Reference,
)
from fwa_mj.plants.base import PlantBase, PlantState
from fwa_mj.registry import (
    CONTROLLERS,
    PLANTS,
    ControllerComponent,
    PlantBuild,
    PlantComponent,
    register_controller,
    register_plant,
)
from fwa_mj.scenario import OutputMismatch
from fwa_mj.schema import ConfigError, num, section
from fwa_mj.sim import ExitStatus, controller_context, make_controller

# ------------------------------------------------------------------ a plant with thrusters

#: the toy plant's actuators: three world-frame thrusters, +-10 N, holding the weight at t = 0
THRUSTERS = ActuatorSet("thrusters", tuple(
    Actuator(f"thrust_{a}", "N", -10.0, 10.0, 0.6 * 9.8 if a == "z" else 0.0,
             doc="ideal, instantaneous") for a in "xyz"))


@dataclass(frozen=True)
class _Cfg:
    gain: float = num(1.0, "toy gain", lo=0)


@dataclass(frozen=True)
class ThrusterMassSettings:
    thruster_mass: _Cfg = section(_Cfg, "the toy plant's settings")


class ThrusterMass(PlantBase):
    """A point mass pushed by three world-frame thrusters; it takes only their commands."""

    def __init__(self, b: PlantBuild):
        self.control_period_s = b.scenario.control_period_s
        self.m, self.g = b.aircraft.mass_kg, b.aircraft.gravity_mps2
        self.s = PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
        self.got: list[np.ndarray] = []  # what reached the thrusters, per period

    def reset(self, state: PlantState) -> None:
        self.s = state.copy()

    def step(self, t: float, F_B: np.ndarray, M_B: np.ndarray) -> None:
        raise AssertionError("the runner gave a wrench to a plant that takes none")

    def step_actuators(self, t: float, u: np.ndarray) -> None:
        F = np.clip(u, THRUSTERS.lower, THRUSTERS.upper)
        self.got.append(F)
        a, h = F / self.m - np.array([0.0, 0.0, self.g]), self.control_period_s
        self.s.p_W = self.s.p_W + self.s.v_W * h + 0.5 * a * h * h
        self.s.v_W = self.s.v_W + a * h

    def state(self) -> PlantState:
        return self.s.copy()

    def applied(self) -> tuple[np.ndarray, np.ndarray]:
        return (self.got[-1] if self.got else np.zeros(3)), np.zeros(3)

    def history(self, n: int) -> dict[str, Any]:
        return {"thrust_applied": np.array(self.got[:n])}


@dataclass(frozen=True)
class _Pd:
    kp: float = num(4.0, "toy gain", lo=0)


@dataclass(frozen=True)
class ThrustPdSettings:
    thrust_pd: _Pd = section(_Pd, "the toy controller's settings")


class ThrustPd:
    """A PD on position that asks its thrusters directly; `script(t, u) -> Command` may spoil
    the command to test what the runner does with it."""

    script: Any = None

    def __init__(self, ctx: ControllerContext):
        self.ctx = ctx
        self.asked: list[np.ndarray] = []

    def reset(self, measurement: Measurement) -> None:
        pass

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        e, ev = reference.p_W - measurement.p_W, reference.v_W - measurement.v_W
        u = self.ctx.mass_kg * (16.0 * e + 8.0 * ev + np.array([0.0, 0.0, 9.8]))
        if t >= 0.3:
            u = u + np.array([25.0, 0.0, 0.0])  # beyond the +10 N bound: clipped, counted
        self.asked.append(u)
        if ThrustPd.script is not None:
            return ThrustPd.script(t, u)
        return Command(actuators=u)


@pytest.fixture
def thrusters() -> Iterator[list[ThrustPd]]:
    built: list[ThrustPd] = []

    def build(sc: Any, ctx: ControllerContext) -> ThrustPd:
        built.append(ThrustPd(ctx))
        return built[-1]

    register_plant(PlantComponent(
        name="thruster_mass", doc="a point mass on three thrusters",
        settings=ThrusterMassSettings, build=ThrusterMass,
        outputs=lambda sc: ("thrusters",), outputs_doc="it has thrusters and nothing else",
        actuators=lambda sc, output: THRUSTERS, aero_database=lambda sc, output: "a table"),
        replace=True)
    register_controller(ControllerComponent(
        name="thrust_pd", doc="a PD on the thrusters", settings=ThrustPdSettings,
        build=build, output=lambda sc: "thrusters"), replace=True)
    yield built
    ThrustPd.script = None
    PLANTS.remove("thruster_mass")
    CONTROLLERS.remove("thrust_pd")


TOY = {"plant.kind": "thruster_mass", "controller.kind": "thrust_pd"}
HOLD = {"name": "thrusters", "duration_s": 1.0, "evaluation_start_s": 0.0,
        "reference": {"kind": "step", "target_m": [0.0, 0.0, 0.5], "time_s": 0.0}}


def test_an_actuator_output_reaches_the_plants_actuators_as_asked(
        thrusters: list[ThrustPd]) -> None:
    sc = make_scenario(HOLD, TOY)
    ctx = controller_context(sc)
    assert ctx.output == "thrusters" and ctx.actuators == THRUSTERS
    assert ctx.aero_database == "a table"  # what the plant's component gives a flight computer
    res = simulate(sc)
    assert res.status is ExitStatus.COMPLETED, res.reason
    asked = np.array(thrusters[-1].asked)
    np.testing.assert_array_equal(res.actuator_cmd, asked)  # what the controller asked
    np.testing.assert_array_equal(res.extra["thrust_applied"],
                                  np.clip(asked, -10.0, 10.0))  # what the thrusters did
    assert np.isnan(res.F_cmd).all() and np.isnan(res.M_cmd).all()  # no wrench was asked
    # the loop closed through the thrusters: the mass rose to the 0.5 m reference
    assert abs(res.p_W[-1, 2] - 0.5) < 0.05


def test_a_delayed_actuator_command_finds_the_actuators_at_their_initial_values(
        thrusters: list[ThrustPd]) -> None:
    res = simulate(make_scenario(HOLD, {**TOY, "faults.actuator_delay_periods": 3}))
    got, asked = res.extra["thrust_applied"], res.actuator_cmd
    np.testing.assert_array_equal(got[:3], np.tile(THRUSTERS.initial, (3, 1)))
    np.testing.assert_array_equal(got[3:], np.clip(asked[:-3], -10.0, 10.0))


def test_a_controller_whose_output_the_plant_cannot_take_is_refused_at_load(
        thrusters: list[ThrustPd]) -> None:
    with pytest.raises(ConfigError) as e:  # a wrench on the thrusters
        make_scenario(HOLD, {"plant.kind": "thruster_mass"})
    [issue] = e.value.issues
    assert isinstance(issue, OutputMismatch) and issue.path == "controller.kind"
    assert ("the ladrc_mpc controller outputs a body wrench (F_B, M_B), but the thruster_mass "
            "plant with plant.kind: thruster_mass takes the actuator commands 'thrusters' "
            "only. It has thrusters and nothing else.") in issue.message
    with pytest.raises(ConfigError) as e:  # the thrusters on the reduced plant
        make_scenario(HOLD, {"controller.kind": "thrust_pd"})
    [issue] = e.value.issues
    assert "the thrust_pd controller outputs the actuator commands 'thrusters'" in issue.message
    assert "reduced plant with plant.kind: reduced takes a body wrench (F_B, M_B) only" in \
        issue.message
    assert thrusters == []  # nothing was built


SPOILED = {
    # name: (command from the asked u, words of the reason)
    "a wrench instead": (lambda t, u: Command(F_B=u, M_B=np.zeros(3)),
                         "declared to output the actuator commands 'thrusters', got a body "
                         "wrench"),
    "a wrench besides": (lambda t, u: Command(F_B=u, M_B=np.zeros(3), actuators=u),
                         "got a body wrench"),
    "none": (lambda t, u: Command(), "Command.actuators: the controller is declared to output"
             " the actuator commands 'thrusters' (thrust_x, thrust_y, thrust_z), got none"),
    "wrong shape": (lambda t, u: Command(actuators=np.zeros(4)),
                    "expected 3 numbers (thrust_x, thrust_y, thrust_z), got shape (4,)"),
    "not numbers": (lambda t, u: Command(actuators=["a", "b", "c"]), "Command.actuators"),
    "NaN": (lambda t, u: Command(actuators=u * np.nan), "non-finite command"),
}


@pytest.mark.parametrize("case", list(SPOILED))
def test_an_actuator_command_that_is_not_the_declared_one_ends_the_run_as_invalid(
        thrusters: list[ThrustPd], case: str) -> None:
    spoil, words = SPOILED[case]
    ThrustPd.script = lambda t, u: Command(actuators=u) if t < 0.5 else spoil(t, u)
    res = simulate(make_scenario(HOLD, TOY))
    assert res.status is ExitStatus.INVALID and words in res.reason, res.reason
    # what flew is kept (a non-finite command's own row too, as for a wrench: docs/design.md
    # "Hostile input"), and the bad command never reached the thrusters
    assert "t = 0.500 s" in res.reason and res.n == (51 if case == "NaN" else 50)
    assert len(res.extra["thrust_applied"]) == 50


def test_a_wrench_controller_returning_actuator_commands_ends_the_run_as_invalid(
        tmp_path: Path) -> None:
    (tmp_path / "ctl.py").write_text(
        "import numpy as np\nfrom fwa_mj.control.base import Command\n"
        "class C:\n    def __init__(self, params, ctx):\n        pass\n"
        "    def reset(self, m):\n        pass\n"
        "    def update(self, t, m, r):\n        return Command(actuators=np.zeros(5))\n")
    sc = make_scenario(HOLD, {"controller.kind": "custom",
                              "controller.entry": f"{tmp_path / 'ctl.py'}:C"})
    res = simulate(sc)
    assert res.status is ExitStatus.INVALID
    assert ("the controller is declared to output a body wrench (F_B, M_B), got actuator "
            "commands") in res.reason


# ------------------------------------------------------------------ the MuJoCo plant, flapping


class GainMatrix:
    """A controller of this file's own that flies the flapping aircraft by its actuators:
    u = trim + K x, the trim the map's level flight at the reference's speed, x the errors of
    height, climb rate, airspeed, pitch (and its integral: the free aircraft's pitch balance
    is not the held-body map's), cross track, bank and sideslip, from the readings' means over
    the last wingbeat (at the trim's frequency: a mean over a whole beat removes the beat).
    Crude on purpose: the rig's job is to fly it, not to make it good."""

    output = "flapping"

    def __init__(self, params: dict[str, Any], ctx: ControllerContext):
        assert ctx.actuators is not None and ctx.aero_database is not None
        self.ctx, self.map, self.acts = ctx, ctx.aero_database, ctx.actuators
        deg = math.radians(1.0)
        roll = np.array([-1.0, -3.0, -13.0]) * deg  # amplitude difference per e_y, e_vy, phi
        #                  e_z  e_vz  i_th  th    q     e_y      e_vy     phi      beta
        self.K = np.array([[0.5, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],         # f Hz
                           [0.0, 0.0, 0.0, 0.0, 0.0, *roll, 0.0],                  # A_L
                           [0.0, 0.0, 0.0, 0.0, 0.0, *-roll, 0.0],                 # A_R
                           [0.0, 0.0, -1.6, -1.6, -0.2, 0.0, 0.0, 0.0, 0.0],      # elevator
                           [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3]])        # rudder
        self.ts = ctx.control_period_s
        self.u0: np.ndarray | None = None
        self.asked: list[np.ndarray] = []

    def reset(self, measurement: Measurement) -> None:
        self.window: list[np.ndarray] = []
        self.i_th = 0.0

    def _trim(self, V: float) -> np.ndarray:
        from scipy.optimize import least_squares

        lo, hi = self.acts.lower, self.acts.upper

        def residual(x: np.ndarray) -> list[float]:
            w = self.map.wrench(V, np.clip([x[0], x[1], x[1], x[2], 0.0], lo, hi))
            return [w[0], w[2] - self.ctx.mass_kg * self.ctx.gravity_mps2, 10 * w[4]]

        x = least_squares(residual, [self.acts.initial[0], self.acts.initial[1], 0.0],
                          bounds=(lo[[0, 1, 3]], hi[[0, 1, 3]])).x
        return np.array([x[0], x[1], x[1], x[2], 0.0])

    def update(self, t: float, m: Measurement, ref: Reference) -> Command:
        track = ref.v_W / np.linalg.norm(ref.v_W)
        if self.u0 is None:
            self.V0 = float(np.linalg.norm(ref.v_W))
            self.u0 = self._trim(self.V0)
        assert m.v_air_B is not None
        raw = np.concatenate([m.p_W, m.v_W, m.euler, m.omega_B, m.v_air_B])
        self.window.append(raw)
        del self.window[:-max(1, int(round(1.0 / (self.u0[0] * self.ts))))]
        x_f = np.mean(self.window, axis=0)
        p, v, (phi, th, _), q, air = x_f[0:3], x_f[3:6], x_f[6:9], x_f[10], x_f[12:15]
        V = float(np.linalg.norm(air))
        e, left = ref.p_W - p, np.array([-track[1], track[0], 0.0])
        V_cmd = self.V0 + float(np.clip(0.3 * (e @ track), -0.5, 0.5))
        th_cmd = float(np.clip(0.1 * (V_cmd - V), -0.17, 0.17))  # nose down to speed up
        self.i_th = float(np.clip(self.i_th + (th - th_cmd) * self.ts, -0.2, 0.2))
        x = np.array([e[2], ref.v_W[2] - v[2], self.i_th, th - th_cmd, q, e @ left,
                      (ref.v_W - v) @ left, phi, math.asin(np.clip(air[1] / V, -1, 1))])
        u = self.u0 + self.K @ x
        if CLIP_S[0] <= t < CLIP_S[1]:
            u = u + np.array([5.0, 0.0, 0.0, 0.0, 0.0])  # beyond the 9 Hz bound: clipped
        self.asked.append(u)
        return Command(actuators=u)


#: when GainMatrix asks 5 Hz beyond the frequency's bound (s)
CLIP_S = (2.0, 2.05)
#: the shipped flapping_cruise, shortened for the suite (its gust at 10 s is not reached)
SHORT_CRUISE = {"duration_s": 4.0, "evaluation_start_s": 1.0}


def test_a_custom_controller_of_this_file_flies_flapping_cruise_by_its_actuators(
        tmp_path: Path) -> None:
    """The first 4 s of the shipped scenario, MuJoCo plant, flapping mode, flown by the
    actuators of GainMatrix; the commands beyond a bound are clipped and counted."""
    from fwa_mj.plants.flapping.settings import OUTPUT
    from fwa_mj.plants.mujoco.analysis.tunnel import map_key

    sc = make_scenario("flapping_cruise", {"controller.kind": "custom",
                                           "controller.entry": f"{__file__}:GainMatrix",
                                           "controller.output": OUTPUT, **SHORT_CRUISE})
    ctx = controller_context(sc)
    assert ctx.output == "flapping" and ctx.actuators is not None
    assert ctx.actuators.names == ("frequency", "amplitude_left", "amplitude_right",
                                   "elevator", "rudder")
    np.testing.assert_allclose(ctx.actuators.lower, [3.0, *np.radians([5, 5, -30, -30])])
    np.testing.assert_allclose(ctx.actuators.upper, [9.0, *np.radians([60, 60, 30, 30])])
    np.testing.assert_allclose(ctx.actuators.initial, [5.5, *np.radians([30, 30, 0, 0])])
    assert [a.time_constant_s for a in ctx.actuators.actuators] == [0.15, 0.18, 0.18, None,
                                                                     None]
    assert ctx.actuators.actuators[3].rate_limit_per_s == pytest.approx(math.radians(300))
    assert ctx.aero_database.key == map_key(sc)  # the allocator's map: the flight computer's
    ctrl = make_controller(sc)  # as a run builds it: this file imported by the rig
    res = simulate(sc, controller=ctrl)
    assert res.status is ExitStatus.COMPLETED, res.reason
    assert res.t_end_s == SHORT_CRUISE["duration_s"]
    asked = np.array(ctrl.asked)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(res.actuator_cmd, asked)
    act = res.extra["actuators"]
    np.testing.assert_array_equal(act["command"], np.clip(asked, ctx.actuators.lower,
                                                          ctx.actuators.upper))
    assert np.isnan(res.F_cmd).all() and "demand" not in res.extra["allocation"]
    metrics = compute_metrics(res)
    beyond = int(np.sum(asked[:, 0] > ctx.actuators.upper[0]))
    assert metrics["actuation"]["commands_clipped"]["frequency"] == beyond >= round(
        (CLIP_S[1] - CLIP_S[0]) / sc.control_period_s)
    _the_recording_shows_the_asked_commands_and_the_air_data(res, metrics, asked, tmp_path)
    # the delivered wrench is the map's at the actuators' state at each period's end, at the
    # airspeed there (the next period's air data: truth, no noise in this scenario)
    from fwa_mj.plants.flapping.wrench_map import air_data

    wmap = ctx.aero_database
    for k in (100, 250, res.n - 2):  # (the last period's end is in no row)
        V, alpha, beta = air_data(res.extra["meas_v_air_B"][k + 1])
        np.testing.assert_allclose(
            np.concatenate([res.F_applied[k], res.M_applied[k]]),
            wmap.wrench(V, res.extra["allocation"]["settings"][k], alpha, beta), rtol=0,
            atol=1e-9)


def _the_recording_shows_the_asked_commands_and_the_air_data(
        res: Any, metrics: dict[str, Any], asked: np.ndarray, tmp_path: Path) -> None:
    """The Actuators tab draws what the controller asked (beyond the bound too) beside the
    clipped command and the bounds; the Air tab the true airspeed and angle of attack."""
    from test_record import NS, Readback, _verify

    from fwa_mj import record
    from fwa_mj.plants.mujoco.metrics import air_data

    path = record.write_recording(res, metrics, tmp_path / "flap.rrd", active_tab="Air")
    assert _verify(path).returncode == 0
    rb = Readback(path)
    assert {"/plots/actuators/frequency/asked", "/plots/actuators/frequency/range",
            "/plots/air/airspeed", "/plots/air/angle_of_attack", "/plots/air/sideslip"} \
        <= rb.entities
    t, vals = rb.column("/plots/actuators/frequency/asked:Scalars:scalars")
    rows = np.round(t / (res.scenario.control_period_s * NS)).astype(int)
    np.testing.assert_array_equal(np.array(vals)[:, 0], asked[rows, 0])
    assert max(v[0] for v in vals) > 9.0  # the asked beyond the bound is drawn as asked
    V, alpha, _ = air_data(res)
    for what, x in (("airspeed", V), ("angle_of_attack", np.degrees(alpha))):
        t, vals = rb.column(f"/plots/air/{what}:Scalars:scalars")
        rows = np.round(t / (res.scenario.control_period_s * NS)).astype(int)
        np.testing.assert_allclose(np.array(vals)[:, 0], x[rows], rtol=0, atol=1e-9)
    assert 4.0 < float(np.nanmean(V)) < 6.0  # the 5 m/s cruise


EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "flapping_level.py"


@pytest.mark.parametrize("plant", ["mujoco_wrench", "reduced"])
def test_an_actuator_controller_on_a_plant_without_those_actuators_exits_2_before_flying(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], plant: str) -> None:
    """Through the command line, as a user meets it: the example's controller on the MuJoCo
    plant's wrench mode, or on the reduced plant, is refused with exit 2 and a reason, and
    nothing is written."""
    sets = (["--set", "plant.mujoco.actuation=wrench"] if plant == "mujoco_wrench"
            else ["--plant", "reduced"])
    code = main(["run", "flapping_cruise", "--entry", f"{EXAMPLE}:LevelFlight", "--set",
                 "controller.output=flapping", *sets, "--out", str(tmp_path), "--no-record",
                 "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert ("controller.output: the custom controller outputs the actuator commands "
            "'flapping', but the") in err
    if plant == "mujoco_wrench":
        assert "plant.mujoco.actuation: wrench takes a body wrench (F_B, M_B) only" in err, err
    else:
        assert "plant.kind: reduced takes a body wrench (F_B, M_B) only" in err, err
    assert "with plant.mujoco.actuation: flapping." in err  # and what would take them
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # refused before anything flew


def test_the_flapping_example_flies_flapping_cruise_by_its_actuators(tmp_path: Path) -> None:
    """examples/flapping_level.py by `fwa-mj run`, shortened; its commands reach the actuators
    and the metrics say how often one was beyond a bound."""
    code = main(["run", "flapping_cruise", "--entry", f"{EXAMPLE}:LevelFlight", "--set",
                 "controller.output=flapping", "--set", "duration_s=4", "--set",
                 "evaluation_start_s=1", "--out", str(tmp_path), "--no-record", "--quiet"])
    assert code == 0
    m = json.loads((tmp_path / "flapping_cruise-mujoco-custom.metrics.json").read_text())
    assert m["status"] == "completed", m["reason"]
    assert m["actuation"]["mode"] == "flapping"
    # flying at all: a wrong-signed loop falls metres in 4 s (the 5 m/s cruise covers 20 m)
    assert m["position_rmse_m"]["norm"] < 2.0
