"""The §13 sensors and estimators (docs/design.md §13).

IMU: the Allan deviation of a long static record shows the configured noise density (slope -1/2)
and bias walk; the accelerometer reads +g along body z at rest and zero in free fall, on both
plants; the MuJoCo plant's IMU (MJCF sensors sampled in the physics loop) equals the reduced
plant's (computed from the state) when the MuJoCo aircraft is one rigid body.
Estimators: the Kalman filter's delayed update equals fusing the same fix on time; with
noise-free sensors the estimates converge to the truth from a wrong start; with the datasheet
noise the KF's normalised innovations are white (NIS test); a user's estimator plugs in.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from conftest import make_scenario

from fwa_mj.config import Scenario
from fwa_mj.control.base import Measurement
from fwa_mj.estimators.kf import KalmanEstimator, PositionKf
from fwa_mj.imu import ImuErrorModel, allan_deviation
from fwa_mj.metrics import compute_metrics
from fwa_mj.plants.base import PlantState
from fwa_mj.registry import ESTIMATORS, EstimatorComponent, register_estimator
from fwa_mj.rotations import euler_to_quat, quat_to_rotmat
from fwa_mj.scenario import ConfigError
from fwa_mj.sensors import Fix, SensorSuite, source_rng
from fwa_mj.sim import make_plant, simulate

HOVER = {"name": "hover", "duration_s": 10.0, "evaluation_start_s": 2.0,
         "initial": {"position_m": [0.0, 0.0, 1.0]},
         "reference": {"kind": "step", "start_m": [0, 0, 1], "target_m": [0, 0, 1]}}

QUIET_IMU = {  # every IMU error off
    "sensors.imu.gyro.noise_density_radps_rthz": 0.0, "sensors.imu.gyro.bias_walk_radps2_rthz": 0.0,
    "sensors.imu.gyro.turn_on_bias_radps": 0.0, "sensors.imu.gyro.scale_factor_sigma": 0.0,
    "sensors.imu.accel.noise_density_mps2_rthz": 0.0, "sensors.imu.accel.bias_walk_mps3_rthz": 0.0,
    "sensors.imu.accel.turn_on_bias_mps2": 0.0, "sensors.imu.accel.scale_factor_sigma": 0.0}


# ------------------------------------------------------------------------------ IMU


def test_allan_deviation_shows_the_noise_density_and_the_bias_walk() -> None:
    N, K, dt = 4.887e-5, 1e-5, 0.01  # the default gyro's N, its bias walk; 100 Hz
    mdl = ImuErrorModel(dt_s=dt, noise_density=N, bias_walk=K, turn_on_bias=0.0,
                        scale_factor_sigma=0.0, range_=1e9, rng=np.random.default_rng(1))
    y = mdl.measure(np.zeros((2_000_000, 3)))  # 20000 s static record
    m = np.unique(np.logspace(0, 5, 30).astype(np.int64))
    tau = m * dt
    for axis in range(3):
        ad = allan_deviation(y[:, axis], dt, m)
        # slope -1/2 where white noise dominates (tau 0.01 .. 0.1 s)
        slope = math.log(ad[m == 10][0] / ad[0]) / math.log(10.0)
        assert slope == pytest.approx(-0.5, abs=0.05)
        # sigma^2 = N^2 / tau + K^2 tau / 3, fitted with relative weights
        A = np.c_[1.0 / tau, tau / 3.0] / ad[:, None] ** 2
        c = np.linalg.lstsq(A, np.ones_like(tau), rcond=None)[0]
        assert math.sqrt(c[0]) == pytest.approx(N, rel=0.1)
        assert math.sqrt(c[1]) == pytest.approx(K, rel=0.1)


def test_error_model_scale_bias_and_saturation() -> None:
    mdl = ImuErrorModel(dt_s=0.001, noise_density=0.0, bias_walk=0.0, turn_on_bias=0.1,
                        scale_factor_sigma=0.01, range_=5.0, rng=np.random.default_rng(3))
    x = np.array([[1.0, -2.0, 3.0], [100.0, -100.0, 0.0]])
    y = mdl.measure(x)
    np.testing.assert_allclose(y[0], x[0] * mdl.scale + mdl.bias, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(y[1, :2], [5.0, -5.0])


def _imu_plant(plant: str, **extra: object) -> Scenario:
    ov: dict[str, object] = {"plant.kind": plant, "sensors.imu.enabled": True, **QUIET_IMU}
    if plant == "mujoco":
        ov.update({"plant.mujoco.flapping.hold": True, "plant.mujoco.flapping.bias_deg": 0.0,
                   "plant.mujoco.aero.wings": False, "plant.mujoco.aero.fuselage": False,
                   "plant.mujoco.aero.tail": False})
    ov.update(extra)
    return make_scenario(None, ov)


@pytest.mark.parametrize("plant", ["reduced", "mujoco"])
def test_accelerometer_reads_g_at_rest_and_zero_in_free_fall(plant: str) -> None:
    sc = _imu_plant(plant)
    ac = sc.aircraft
    pl = make_plant(sc)
    q = euler_to_quat(0.3, -0.2, 1.0)  # tilted: the body sees gravity's reaction R^T g e_z
    pl.reset(PlantState(np.zeros(3), np.zeros(3), q, np.zeros(3)))
    R = quat_to_rotmat(q)
    F_hold = R.T @ np.array([0.0, 0.0, ac.mass_kg * ac.gravity_mps2])  # hold it at rest
    pl.step(0.0, F_hold, np.zeros(3))
    imu = pl.imu_samples()
    assert imu is not None and imu.t.shape == (10,)
    np.testing.assert_allclose(imu.accel_B, np.tile(R.T @ [0, 0, ac.gravity_mps2], (10, 1)),
                               atol=1e-9)
    np.testing.assert_allclose(imu.gyro_B, 0.0, atol=1e-12)
    assert np.linalg.norm(pl.state().v_W) < 1e-9  # it really was at rest
    pl.step(0.01, np.zeros(3), np.zeros(3))  # free fall
    np.testing.assert_allclose(pl.imu_samples().accel_B, 0.0, atol=1e-9)  # type: ignore


def test_accelerometer_at_rest_reads_g_up_to_its_noise() -> None:
    sc = make_scenario(None, {"sensors.imu.enabled": True,
                              "sensors.imu.accel.turn_on_bias_mps2": 0.0,
                              "sensors.imu.accel.bias_walk_mps3_rthz": 0.0,
                              "sensors.imu.accel.scale_factor_sigma": 0.0})
    suite = SensorSuite(sc)
    assert suite.accel is not None
    n = 100_000
    y = suite.accel.measure(np.tile([0.0, 0.0, 9.8], (n, 1)))
    sigma = sc.sensors.imu.accel.noise_density_mps2_rthz * math.sqrt(sc.sensors.imu.rate_hz)
    assert np.std(y, axis=0) == pytest.approx([sigma] * 3, rel=0.02)
    assert np.all(np.abs(y.mean(axis=0) - [0, 0, 9.8]) < 4 * sigma / math.sqrt(n))


def _imu_gap(**mujoco_settings: object) -> tuple[float, float]:
    """Largest accelerometer and gyro difference, MuJoCo IMU against the reduced plant's, over
    1 s of one rigid body under a smooth wrench (the reduced plant integrates with RK4)."""
    ov = {f"plant.mujoco.{k}": v for k, v in mujoco_settings.items()}
    mj, rp = make_plant(_imu_plant("mujoco", **ov)), make_plant(_imu_plant("reduced"))
    x0 = PlantState(np.array([0.0, 1.0, 0.5]), np.array([0.3, -0.2, 0.1]),
                    euler_to_quat(0.1, -0.05, 0.3), np.array([0.3, -0.2, 0.5]))
    mj.reset(x0)
    rp.reset(x0)
    worst_a = worst_w = 0.0
    for k in range(100):
        t = 0.01 * k
        F = np.array([0.4 * np.sin(1.3 * t), 0.3 * np.cos(0.7 * t), 5.88 + 0.5 * np.sin(2 * t)])
        M = np.array([0.004 * np.sin(1.7 * t), -0.003 * np.sin(0.9 * t), 0.006 * np.cos(t)])
        mj.step(t, F, M)
        rp.step(t, F, M)
        a, b = mj.imu_samples(), rp.imu_samples()
        assert a is not None and b is not None
        np.testing.assert_allclose(a.t, b.t, atol=1e-12)
        worst_a = max(worst_a, float(np.abs(a.accel_B - b.accel_B).max()))
        worst_w = max(worst_w, float(np.abs(a.gyro_B - b.gyro_B).max()))
    return worst_a, worst_w


def test_mujoco_imu_equals_reduced_imu_for_one_rigid_body() -> None:
    """Reference implementation: MJCF gyro/accelerometer sampled in the physics loop against
    f_B = R^T (a_W + g e_z) from the reduced plant's state (docs/design.md §9 cross-check).
    Both integrate with RK4, the cross-check's integrator (as tests/test_crosscheck.py)."""
    worst_a, worst_w = _imu_gap(integrator="RK4")
    assert worst_a < 1e-6 and worst_w < 1e-6


def test_implicitfast_imu_differs_from_rk4_by_a_first_order_error() -> None:
    """Under implicitfast (semi-implicit Euler, first order) the same body's IMU is
    6.7e-4 m/s^2 and 2.4e-5 rad/s from the RK4 reference at 0.25 ms: the integrator's error,
    not the sensor's, so halving the step halves it."""
    a1, w1 = _imu_gap(integrator="implicitfast", timestep_s=0.00025)
    a2, w2 = _imu_gap(integrator="implicitfast", timestep_s=0.000125)
    assert a1 > 1e-5 and w1 > 1e-7  # well above the RK4 agreement: a real difference
    assert a1 / a2 == pytest.approx(2.0, rel=0.05)
    assert w1 / w2 == pytest.approx(2.0, rel=0.05)


def test_a_new_source_does_not_change_another_sources_draws() -> None:
    sc = make_scenario(None, {"sensors.imu.enabled": True})
    sc2 = make_scenario(None, {"sensors.imu.enabled": True, "sensors.mocap.enabled": True,
                               "sensors.gnss.enabled": True})
    g1, g2 = SensorSuite(sc).gyro, SensorSuite(sc2).gyro
    assert g1 is not None and g2 is not None
    z = np.zeros((50, 3))
    np.testing.assert_array_equal(g1.measure(z), g2.measure(z))
    a = source_rng(0, "mocap").standard_normal(4)
    assert not np.array_equal(a, source_rng(0, "gnss").standard_normal(4))
    assert not np.array_equal(a, source_rng(1, "mocap").standard_normal(4))


def test_position_sources_rate_latency_and_loss() -> None:
    sc = make_scenario(None, {"sensors.gnss.enabled": True, "sensors.gnss.latency_s": 0.15,
                              "sensors.gnss.dropout_probability": 0.3})
    suite = SensorSuite(sc)
    chain = Measurement(0.0, *(np.zeros(3) for _ in range(6)))
    got = []
    for k in range(1000):
        t = 0.01 * k
        s = PlantState(np.array([t, 0.0, 0.0]), np.zeros(3), np.array([1.0, 0, 0, 0]),
                       np.zeros(3))
        for fix in suite.read(k, t, s, 0.0, chain, None).fixes:
            assert fix.t + 0.15 <= t + 1e-9 < fix.t + 0.16  # arrived on the first tick after
            got.append(fix)
    times = np.array([f.t for f in got])
    assert np.allclose(times / 0.1, np.round(times / 0.1))  # taken at 10 Hz
    assert 0.6 < len(got) / 99 < 0.8  # about 30 % lost
    err = np.array([f.value - [f.t, 0, 0] for f in got])
    assert np.std(err, axis=0) == pytest.approx([1.0, 1.0, 2.0], rel=0.25)


# ------------------------------------------------------------------------------ estimators


def _fix(t: float, p: np.ndarray) -> Fix:
    return Fix("mocap", t, p, np.full(3, 0.01))


def test_kf_delayed_update_equals_the_fix_fused_on_time() -> None:
    """A fix that arrives 15 samples late, fused by going back and re-propagating, leaves the
    filter where fusing it on time would have (the delayed-measurement update)."""
    rng = np.random.default_rng(0)
    f = rng.standard_normal((60, 3)) + [0, 0, 9.8]
    R = quat_to_rotmat(euler_to_quat(0.05, -0.02, 0.4))
    fixes = {10: _fix(0.010, np.array([0.1, 0.0, 0.0])),
             25: _fix(0.025, np.array([0.0, 0.2, 0.1])),
             27: _fix(0.027, np.array([0.05, 0.1, -0.1]))}

    def kf() -> PositionKf:
        k = PositionKf(dt_s=0.001, gravity_mps2=9.8, accel_noise=0.1, bias_walk=1e-3,
                       history_samples=100)
        k.reset(np.zeros(3), np.zeros(3), 0.1, 0.1, 0.2)
        return k

    on_time, late = kf(), kf()
    for i in range(60):
        if i in fixes:
            on_time.correct(fixes[i])
        on_time.predict(f[i], R)
        late.predict(f[i], R)
        for j, fx in fixes.items():
            if i + 1 == j + 15:  # 15 samples late, out of order with nothing
                late.correct(fx)
    np.testing.assert_allclose(late.x, on_time.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(late.P, on_time.P, rtol=0, atol=1e-12)
    assert [n[0] for n in late.nis] == ["mocap"] * 3
    np.testing.assert_allclose([n[2] for n in late.nis], [n[2] for n in on_time.nis],
                               rtol=1e-9)  # the same innovations


class _StartedWrong(KalmanEstimator):
    """The KF, started 0.2 m, 0.1 m/s and 6 deg away from the truth."""

    def reset(self, reading):  # type: ignore[no-untyped-def]
        super().reset(reading)
        self.kf.x[0:3] += [0.2, -0.1, 0.15]
        self.kf.x[3:6] += [0.1, 0.0, -0.1]
        e = reading.chain.euler
        self.attitude.reset(euler_to_quat(float(e[0]) + 0.1, float(e[1]) - 0.08,
                                          float(e[2]) + 0.05))


def test_kf_converges_to_the_truth_with_noise_free_sensors() -> None:
    """On the reduced plant the accelerometer reads F_B / m, and the controller points F_B along
    the estimate's own "up": a tilt error shows only once the position loop leans against the
    drift it causes, so the attitude converges through the closed loop (some 10 s here)."""
    sc = make_scenario(HOVER, {"sensors.imu.enabled": True, "sensors.mocap.enabled": True,
                               "sensors.mocap.sigma_m": 1e-9, "sensors.mocap.yaw_sigma_rad": 0.0,
                               "estimator.kind": "kf", "duration_s": 30.0, **QUIET_IMU})
    res = simulate(sc, estimator=_StartedWrong(sc))
    assert res.status.value == "completed"
    p_err = np.linalg.norm(res.meas_p - res.p_W, axis=1)
    v_err = np.linalg.norm(res.extra["meas_v_W"] - res.v_W, axis=1)
    e_err = np.abs(res.meas_euler - res.euler).max(axis=1)
    assert p_err[0] > 0.2 and e_err[0] > 0.09  # it did start wrong
    assert p_err[-100:].max() < 1e-7 and v_err[-100:].max() < 1e-5
    assert e_err[-100:].max() < 1e-4


def test_complementary_filter_converges_to_the_truth_with_noise_free_sensors() -> None:
    """A gyro bias of 0.6 deg/s, learnt from the accelerometer (roll and pitch axes; yaw has no
    reference without motion capture); converges through the closed loop as the KF's test."""
    sc = make_scenario(HOVER, {"sensors.imu.enabled": True, "estimator.kind": "complementary",
                               "sensors.imu.gyro.turn_on_bias_radps": 0.01, "duration_s": 30.0,
                               **{k: v for k, v in QUIET_IMU.items() if "gyro.turn_on" not in k}})
    res = simulate(sc)
    e_err = np.abs(res.meas_euler - res.euler)[:, :2].max(axis=1)  # yaw: no reference
    assert e_err[-100:].max() < 1e-4
    bias = res.extra["gyro_bias_estimate_B"][-1]
    g = SensorSuite(sc).gyro
    assert g is not None
    np.testing.assert_allclose(bias[:2], g.bias[:2], atol=1e-5)  # roll/pitch bias learnt


def _innovations(sc: Scenario) -> tuple[dict[str, Any], dict[str, Any]]:
    m = compute_metrics(simulate(sc))
    return m["estimation"]["nis"]["mocap"], m["estimation"]


KF_CASES = {  # name: (base, overrides)
    "hover": (HOVER, {"sensors.imu.enabled": True, "sensors.mocap.enabled": True,
                      "estimator.kind": "kf"}),
    "helix": ("paper_spiral_imu_mocap", {"duration_s": 16.0}),
}


@pytest.mark.parametrize("plant", ["reduced", pytest.param("mujoco", marks=pytest.mark.slow)])
@pytest.mark.parametrize("case", ["hover", "helix"])
def test_kf_innovations_are_consistent_with_the_datasheet_noise(case: str, plant: str) -> None:
    """NIS test (ICM-42688-P noise, mocap at 0.5 mm, the 12-state filter with its tilt-error
    states): mean NIS within 10 % of chi^2(3)'s 3, the lag-1 autocorrelation of the whitened
    innovations below 0.15, position error below 1 mm. Measured (mean NIS; lag-1 with its 95 %
    band 2/sqrt(m)): hover reduced 2.76, -0.105 (0.071); hover MuJoCo 2.93, -0.079; helix
    reduced 2.86, -0.053 (0.053); helix MuJoCo 3.09, 0.024. The 9-state filter gave 3.16, 5.40,
    5.75 and 6.82 with lag-1 up to 0.52 (next test): the tilt states remove the correlated
    error; what is left is a slight negative correlation where nothing accelerates (the tilt
    model then allows more than happens), docs/design.md §13."""
    base, ov = KF_CASES[case]
    nis, est = _innovations(make_scenario(base, {**ov, "plant.kind": plant}))
    assert nis["mean_nis"] == pytest.approx(3.0, rel=0.1)
    assert abs(nis["lag1_autocorrelation"]) < 0.15
    assert est["position_rmse_m"] < 1e-3


def test_without_tilt_states_the_helix_innovations_are_correlated() -> None:
    """The cause: with tilt_sigma_rad = 0 (the 9-state filter) the attitude filter's reading of
    the helix's centripetal acceleration as tilt (4 deg of roll error) goes into the KF's
    acceleration as a slowly turning error its white process noise cannot represent: mean
    NIS 5.8, lag-1 autocorrelation 0.46, far outside their bands."""
    base, ov = KF_CASES["helix"]
    nis, est = _innovations(make_scenario(base, {**ov, "estimator.kf.tilt_sigma_rad": 0.0}))
    assert nis["mean_nis"] > nis["band_95"][1] + 1.0
    assert nis["lag1_autocorrelation"] > 5 * nis["lag1_band_95"]
    assert abs(est["attitude_mean_error_rad"]["roll"]) > math.radians(2.0)


def test_a_users_estimator_plugs_in_and_the_controller_flies_on_it() -> None:
    @dataclasses.dataclass(frozen=True)
    class OffsetSettings:
        pass

    class Offset:
        def reset(self, reading):  # type: ignore[no-untyped-def]
            pass

        def update(self, t, reading):  # type: ignore[no-untyped-def]
            c = reading.chain
            return Measurement(t, c.p_W + [0.0, 0.0, 0.1], c.v_W, c.euler, c.omega_B,
                               c.applied_F_B, c.applied_M_B)

        def history(self, n):  # type: ignore[no-untyped-def]
            return {}

    register_estimator(EstimatorComponent(name="offset_test", doc="z reads 10 cm high",
                                          settings=OffsetSettings,
                                          build=lambda sc, ctx: Offset()), replace=True)
    try:
        sc = make_scenario(HOVER, {"estimator.kind": "offset_test", "duration_s": 5.0})
        res = simulate(sc)
        # the controller holds the estimate at 1 m, so the aircraft sits 10 cm low
        assert np.mean(res.p_W[-100:, 2]) == pytest.approx(0.9, abs=2e-3)
    finally:
        ESTIMATORS.remove("offset_test")


def test_estimator_truth_is_the_measurement_chain() -> None:
    sc = make_scenario(HOVER, {"noise.position_sigma_m": 0.01, "duration_s": 3.0})
    a = simulate(sc)
    assert "estimation" not in compute_metrics(a)  # truth adds no metrics
    b = simulate(make_scenario(HOVER, {"noise.position_sigma_m": 0.01, "duration_s": 3.0,
                                       "estimator.kind": "truth"}))
    np.testing.assert_array_equal(a.meas_p, b.meas_p)


@pytest.mark.parametrize(("overrides", "key"), [
    ({"estimator.kind": "kf"}, "sensors.imu.enabled"),
    ({"estimator.kind": "kf", "sensors.imu.enabled": True}, "sensors.mocap.enabled"),
    ({"estimator.kind": "complementary"}, "sensors.imu.enabled"),
    ({"sensors.imu.enabled": True, "sensors.imu.rate_hz": 330.0}, "sensors.imu.rate_hz"),
    ({"sensors.gnss.enabled": True, "sensors.gnss.rate_hz": 300.0}, "sensors.gnss.rate_hz"),
    ({"sensors.imu.enabled": True, "sensors.imu.rate_hz": 2000.0},
     "plant.reduced.substeps"),
    ({"sensors.imu.enabled": True, "sensors.imu.rate_hz": 3000.0, "plant.kind": "mujoco"},
     "sensors.imu.rate_hz"),
    ({"estimator.kind": "ekf"}, "estimator.kind"),
])
def test_bad_sensor_and_estimator_settings_are_named(overrides: dict[str, object],
                                                     key: str) -> None:
    with pytest.raises(ConfigError) as err:
        make_scenario(None, overrides)
    assert any(issue.path == key for issue in err.value.issues), str(err.value)


def test_mujoco_accelerometer_integrates_to_the_flapping_aircrafts_velocity() -> None:
    """On the flapping MuJoCo plant (RK4) the delta-velocity accelerometer, rotated with the
    attitude, sums over a period to the true change of velocity (to the rotation within the
    period, ~1e-3 m/s); the MJCF accelerometer's first-stage samples miss it by about twice
    as much (median 3.1e-3 against 1.4e-3 m/s, measured with the inputs coupled per RK4
    stage; with them held over a step the gap was over 5x, docs/design.md §13)."""
    sc = make_scenario("mujoco_hover", {"sensors.imu.enabled": True, **QUIET_IMU})
    pl = make_plant(sc)
    pl.reset(PlantState(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([1.0, 0, 0, 0]),
                        np.zeros(3)))
    F = np.array([0.0, 0.0, 5.88])
    miss, miss_instant = [], []
    for k in range(30):
        s0 = pl.state()
        pl.step(0.01 * k, F, np.zeros(3))
        s1 = pl.state()
        imu = pl.imu_samples()
        assert imu is not None
        R = quat_to_rotmat(s0.q_WB)
        g = np.array([0.0, 0.0, sc.aircraft.gravity_mps2])
        dv = (s1.v_W - s0.v_W)
        miss.append(np.abs(sum(R @ f - g for f in imu.accel_B) * 1e-3 - dv).max())
        miss_instant.append(np.abs(sum(R @ f - g for f in pl.imu_accel_instant_B) * 1e-3
                                   - dv).max())
    assert max(miss[10:]) < 5e-3
    assert np.median(miss_instant[10:]) > 1.5 * np.median(miss[10:])


def test_sensordata_after_mj_step_is_the_steps_starting_state() -> None:
    """Why the MuJoCo plant reads its gyro right after mj_step at no extra cost: with RK4 the
    sensors after a step equal an independent mj_forward at the step's starting state and
    inputs (a tiny inline model)."""
    import mujoco

    xml = """<mujoco><option timestep="0.001" integrator="RK4"/><worldbody>
      <body name="b" pos="0 0 1"><freejoint/><geom size="0.1" mass="1" contype="0"
      conaffinity="0"/><site name="imu" pos="0.1 0 0"/></body></worldbody>
      <sensor><gyro site="imu"/><accelerometer site="imu"/></sensor></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qvel[3:6] = [0.3, 2.0, 1.0]
    for k in range(5):
        d.xfrc_applied[1] = [1.0 * k, 0.0, 3.0, 0.1, 0.0, 0.0]
        ref = mujoco.MjData(m)
        ref.qpos[:], ref.qvel[:], ref.xfrc_applied[:] = d.qpos, d.qvel, d.xfrc_applied
        mujoco.mj_forward(m, ref)
        mujoco.mj_step(m, d)
        np.testing.assert_array_equal(d.sensordata, ref.sensordata)


# ------------------------------------------------------------------------------ merged with main


@pytest.mark.parametrize("actuation", ["wrench", "flapping"])
def test_the_mujoco_imu_samples_in_both_actuation_modes(actuation: str) -> None:
    """The IMU sampling in the physics loop coexists with the actuation modes: a period
    flown gives one finite sample per IMU period."""
    ov: dict[str, object] = {"plant.kind": "mujoco", "sensors.imu.enabled": True,
                             "sensors.imu.rate_hz": 1000.0, **QUIET_IMU,
                             "plant.mujoco.actuation": actuation}
    if actuation == "flapping":
        ov["plant.mujoco.flapping.hold"] = False
    sc = make_scenario(None, ov)
    pl = make_plant(sc)
    pl.reset(PlantState(np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([1.0, 0, 0, 0]),
                        np.zeros(3)))
    pl.step(0.0, np.array([0.0, 0.0, 5.0]), np.zeros(3))
    imu = pl.imu_samples()
    assert imu is not None
    n = round(sc.control_period_s * sc.sensors.imu.rate_hz)
    assert imu.t.shape == (n,) and imu.gyro_B.shape == imu.accel_B.shape == (n, 3)
    assert np.all(np.isfinite(imu.gyro_B)) and np.all(np.isfinite(imu.accel_B))


def test_model_check_needs_the_imu_names_only_when_the_imu_is_on(tmp_path) -> None:
    """The shipped model passes the load-time name check with the IMU on and off; a model
    without the imu site and sensors flies with the IMU off and is refused, naming them,
    with it on."""
    from fwa_mj.paths import data_root
    from fwa_mj.plants.mujoco import checks

    for on in (False, True):
        assert checks(make_scenario(None, {"plant.kind": "mujoco",
                                           "sensors.imu.enabled": on}), None) == []
    xml = (data_root() / "models" / "ornithopter.xml").read_text()
    for cut in ('<gyro name="imu_gyro" site="imu"/>', '<accelerometer name="imu_accel" '
                'site="imu"/>'):
        assert cut in xml
        xml = xml.replace(cut, "")
    xml = xml.replace('<site name="imu"', '<site name="not_the_imu"')
    model = tmp_path / "no_imu.xml"
    model.write_text(xml)
    off = make_scenario(None, {"plant.kind": "mujoco", "plant.mujoco.model": str(model)})
    assert checks(off, tmp_path) == []
    make_plant(off).step(0.0, np.zeros(3), np.zeros(3))  # flies without an IMU
    with pytest.raises(ConfigError, match="lacks: sensor imu_gyro, imu_accel; site imu"):
        make_scenario(None, {"plant.kind": "mujoco", "plant.mujoco.model": str(model),
                             "sensors.imu.enabled": True})
