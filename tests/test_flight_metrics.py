"""How the aircraft flew (fwa_mj/plants/mujoco/metrics.py: flight, control_saturation) against
hand-made runs whose answers are known in closed form: a position error of fixed components
along and across the track, a body yawed onto its path in a known wind, constant wing power
on a straight path, commands beyond their bounds, actuators at a bound a known share of the
time."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from fwa_mj import compute_metrics
from fwa_mj.plants.mujoco.metrics import ACTUATORS, BANK_LATE_S, control_saturation, flight
from fwa_mj.rotations import euler_to_quat
from fwa_mj.scenario import load_scenario

DEG = math.pi / 180.0
NAMES = ("frequency", "amplitude_left", "amplitude_right", "elevator", "rudder")
LOWER = np.array([3.0, 5 * DEG, 5 * DEG, -30 * DEG, -30 * DEG])
UPPER = np.array([9.0, 60 * DEG, 60 * DEG, 30 * DEG, 30 * DEG])
N, TS = 1000, 0.01


def _run(*, v_ref: np.ndarray, error: np.ndarray, yaw: float = 0.0,
         v_W: np.ndarray | None = None, wind: np.ndarray | None = None,
         asked: np.ndarray | None = None, command: np.ndarray | None = None,
         power_W: float = 2.0, roll: np.ndarray | None = None) -> Any:
    """A 10 s flight at constant velocity: the reference moves at v_ref, the aircraft at v_W
    (default v_ref) with the position error `error` at t = 0 growing by (v_W - v_ref) t."""
    sc = load_scenario("flapping_cruise")
    t = np.arange(N) * TS
    v = v_ref if v_W is None else v_W
    p_ref = t[:, None] * v_ref
    euler = np.zeros((N, 3))
    euler[:, 2] = yaw
    if roll is not None:
        euler[:, 0] = roll
    cmd = np.tile([5.0, 30 * DEG, 30 * DEG, 0.0, 0.0], (N, 1)) if command is None else command
    act = {"names": NAMES, "units": ("Hz",) + ("rad",) * 4, "lower": LOWER, "upper": UPPER,
           "command": cmd, "achieved": cmd.copy(), "rate_limited": np.zeros((N, 5)),
           "residual": np.zeros((N, 6)), "wing_power_W": np.full((N, 2), power_W)}
    extra: dict[str, Any] = {"actuators": act}
    if wind is not None:
        extra["wind_W"] = np.tile(wind, (N, 1))
    return SimpleNamespace(
        scenario=sc, t=t, n=N, t_end_s=N * TS, p_ref=p_ref, v_ref=np.tile(v_ref, (N, 1)),
        p_W=p_ref + error + t[:, None] * (v - v_ref), v_W=np.tile(v, (N, 1)), euler=euler,
        q_WB=np.array([euler_to_quat(*e) for e in euler]), extra=extra,
        actuator_cmd=np.zeros((N, 0)) if asked is None else asked)


ALL = np.ones(N, dtype=bool)


@pytest.mark.parametrize("heading", [0.0, 90.0, -135.0])
def test_along_and_cross_track_errors_are_the_errors_components_in_the_tracks_frame(
        heading: float) -> None:
    """0.3 m behind, 0.2 m left of the track, 0.1 m high, whatever the track's heading."""
    h = heading * DEG
    track, left = np.array([math.cos(h), math.sin(h), 0.0]), np.array([-math.sin(h),
                                                                       math.cos(h), 0.0])
    m = flight(_run(v_ref=5.0 * track, error=-0.3 * track + 0.2 * left + [0, 0, 0.1]), ALL)
    assert m["along_track_error_mean_m"] == pytest.approx(-0.3, abs=1e-12)
    assert m["along_track_rmse_m"] == pytest.approx(0.3, abs=1e-12)
    assert m["cross_track_error_mean_m"] == pytest.approx(0.2, abs=1e-12)
    assert m["cross_track_rmse_m"] == pytest.approx(0.2, abs=1e-12)


def test_a_climbing_reference_counts_the_along_track_error_along_its_climb() -> None:
    """A reference climbing at 3 m/s while moving 4 m/s along x: an error (4, 0, 3)/5 x 0.5 m
    is 0.5 m ahead and on the track."""
    v = np.array([4.0, 0.0, 3.0])
    m = flight(_run(v_ref=v, error=0.5 * v / 5.0), ALL)
    assert m["along_track_error_mean_m"] == pytest.approx(0.5, abs=1e-12)
    assert m["cross_track_error_mean_m"] == pytest.approx(0.0, abs=1e-12)


def test_airspeed_angle_of_attack_and_sideslip_are_the_air_relative_velocitys_in_the_body() -> None:
    """Yawed onto +y, flying (0.5, 5, -0.5) m/s in a 1 m/s tailwind (0, 1, 0): relative to the
    air the body moves (4, -0.5, -0.5) in its own frame (x forward, y left, z up): sinking
    (alpha = atan(0.5 / 4) > 0) and slipping to its right (beta = asin(0.5 / V) > 0)."""
    m = flight(_run(v_ref=np.array([0.0, 5.0, 0.0]), error=np.zeros(3), yaw=90 * DEG,
                    v_W=np.array([0.5, 5.0, -0.5]), wind=np.array([0.0, 1.0, 0.0])), ALL)
    V = math.sqrt(16.0 + 0.25 + 0.25)
    air = m["air"]
    assert air["airspeed_mean_mps"] == pytest.approx(V, abs=1e-9)
    assert air["airspeed_min_mps"] == pytest.approx(V, abs=1e-9)
    assert air["angle_of_attack_mean_deg"] == pytest.approx(math.degrees(math.atan2(0.5, 4.0)),
                                                            abs=1e-7)
    assert air["sideslip_mean_deg"] == pytest.approx(math.degrees(math.asin(0.5 / V)), abs=1e-7)
    assert air["sideslip_rms_deg"] == pytest.approx(air["sideslip_mean_deg"], abs=1e-7)
    still = flight(_run(v_ref=np.array([0.0, 5.0, 0.0]), error=np.zeros(3), yaw=90 * DEG), ALL)
    assert still["air"]["airspeed_mean_mps"] == pytest.approx(5.0, abs=1e-9)  # no wind: v_W
    assert still["air"]["angle_of_attack_mean_deg"] == pytest.approx(0.0, abs=1e-7)


def test_energy_per_metre_is_the_wings_work_over_the_distance_flown() -> None:
    """2 W per wing at 5 m/s: 4 W / 5 m/s = 0.8 J/m, over the window's 4.99 s and 24.95 m."""
    win = np.arange(N) * TS >= 5.0
    m = flight(_run(v_ref=np.array([5.0, 0.0, 0.0]), error=np.zeros(3)), win)
    assert m["wing_energy_J"] == pytest.approx(4.0 * win.sum() * TS, rel=1e-12)
    assert m["path_length_m"] == pytest.approx(5.0 * (win.sum() - 1) * TS, rel=1e-12)
    assert m["energy_per_metre_J_per_m"] == pytest.approx(0.8 * win.sum() / (win.sum() - 1),
                                                          rel=1e-12)


def test_the_late_bank_is_the_mean_roll_of_the_flights_last_seconds() -> None:
    """Roll ramping 0 -> -20 deg over 10 s: its last 5 s average -15 deg."""
    roll = -20 * DEG * np.arange(N) / N
    m = flight(_run(v_ref=np.array([5.0, 0.0, 0.0]), error=np.zeros(3), roll=roll), ALL)
    last = np.arange(N) * TS >= N * TS - BANK_LATE_S
    assert m["bank_mean_last_5s_deg"] == pytest.approx(math.degrees(np.mean(roll[last])),
                                                       abs=1e-12)
    assert m["bank_mean_last_5s_deg"] == pytest.approx(-15.0, abs=0.05)


def test_commands_beyond_a_bound_are_counted_per_actuator() -> None:
    asked = np.tile([5.0, 30 * DEG, 30 * DEG, 0.0, 0.0], (N, 1))
    asked[10:17, 0] = 12.0        # 7 periods above 9 Hz
    asked[500:503, 3] = -40 * DEG  # 3 below the elevator's -30 deg
    asked[600, 4] = 30 * DEG      # at a bound is not beyond it
    asked[700, 1] = np.nan        # an invalid command, not a clipped one
    m = flight(_run(v_ref=np.array([5.0, 0.0, 0.0]), error=np.zeros(3), asked=asked), ALL)
    assert m["commands_clipped"] == {**dict.fromkeys(ACTUATORS), "frequency": 7,
                                     "amplitude_left": 0, "amplitude_right": 0, "elevator": 3,
                                     "rudder": 0}
    wrench = flight(_run(v_ref=np.array([5.0, 0.0, 0.0]), error=np.zeros(3)), ALL)
    assert wrench["commands_clipped"] == dict.fromkeys(ACTUATORS)  # the allocator's, in range


def test_flapping_saturation_is_counted_against_the_actuators_bounds() -> None:
    """A quarter of the periods with the frequency at 9 Hz and another tenth with the rudder
    at -30 deg: 35 % in control.saturation_fraction, whatever the wrench limits say."""
    cmd = np.tile([5.0, 30 * DEG, 30 * DEG, 0.0, 0.0], (N, 1))
    cmd[:250, 0] = 9.0
    cmd[250:350, 4] = -30 * DEG
    run = _run(v_ref=np.array([5.0, 0.0, 0.0]), error=np.zeros(3), command=cmd)
    assert control_saturation(run) == {"saturation_fraction": pytest.approx(0.35, abs=1e-12)}
    wrench_mode = SimpleNamespace(**{**vars(run), "scenario": load_scenario(
        "flapping_cruise", {"plant.mujoco.actuation": "wrench",
                            "controller.kind": "ladrc_mpc"})})  # wrench mode: a wrench law
    assert control_saturation(wrench_mode) is None  # the motors' bounds are the wrench limits


def test_a_flapping_flights_metrics_carry_them(tmp_path: Any) -> None:
    """Through compute_metrics, on a 1 s flapping flight: the keys are there and finite."""
    from fwa_mj import simulate

    sc = load_scenario("flapping_cruise", {"duration_s": 1.0, "evaluation_start_s": 0.5,
                                           "controller.kind": "ladrc_mpc"})  # the allocator's
    m = compute_metrics(simulate(sc))
    act = m["actuation"]
    assert act["air"]["airspeed_mean_mps"] == pytest.approx(5.0, abs=0.5)
    assert act["energy_per_metre_J_per_m"] > 0 and act["path_length_m"] == pytest.approx(
        2.5, abs=0.3)
    assert act["commands_clipped"] == dict.fromkeys(ACTUATORS)  # the allocator flew it
    flown = np.asarray(simulate(sc).extra["actuators"]["command"])  # same flight again
    at = ((flown <= LOWER + 1e-3 * (UPPER - LOWER) / 2)
          | (flown >= UPPER - 1e-3 * (UPPER - LOWER) / 2)).any(axis=1)
    assert m["control"]["saturation_fraction"] == pytest.approx(float(np.mean(at)), abs=1e-12)


def test_the_declared_flight_metrics_are_exactly_what_flight_writes() -> None:
    from fwa_mj.plants.mujoco.metrics import FLIGHT_METRICS

    written = set(flight(_run(v_ref=np.array([5.0, 0.0, 0.0]), error=np.zeros(3)), ALL))
    declared = {d.key.removeprefix("actuation.") for d in FLIGHT_METRICS}
    assert written == declared
    assert all(d.doc and d.key.startswith("actuation.") for d in FLIGHT_METRICS)
