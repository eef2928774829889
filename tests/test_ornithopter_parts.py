"""The ornithopter autopilot's parts against analytic oracles (docs/autopilot.md): the
per-wingbeat mean, the air data's signs, the guidance's bank and height shaping, the
observers of the LADRC option and the rudder-limited turn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fwa_mj.config import HelixRef
from fwa_mj.control.base import Reference
from fwa_mj.control.ornithopter.beat import BeatMean, beat_periods
from fwa_mj.control.ornithopter.config import GuidanceConfig, LadrcOptionConfig, LateralConfig
from fwa_mj.control.ornithopter.controller import AirData, air_data, euler_rates, rotation
from fwa_mj.control.ornithopter.eso import FirstOrderEso, SecondOrderEso
from fwa_mj.control.ornithopter.guidance import PathGuidance
from fwa_mj.control.ornithopter.lateral import LateralControl
from fwa_mj.references import make_reference
from fwa_mj.rotations import euler_to_quat, quat_to_rotmat

TS = 0.01
G = 9.8


def test_beat_mean_removes_the_ripple_and_lags_half_a_beat():
    n = beat_periods(5.0, TS, 100)
    assert n == 20
    mean = BeatMean(2, 100)
    out = None
    for k in range(200):
        ripple = 0.7 * math.sin(2 * math.pi * k / n) + 0.2 * math.cos(4 * math.pi * k / n)
        out = mean.push(np.array([3.0 + ripple, 2.0 * k * TS]), n)
    assert out is not None
    assert out[0] == pytest.approx(3.0, abs=1e-12)  # fundamental and harmonic gone
    k_last = 199
    assert out[1] == pytest.approx(2.0 * (k_last - 0.5 * (n - 1)) * TS, abs=1e-12)


def test_beat_mean_starts_with_the_readings_it_has():
    mean = BeatMean(1, 50)
    assert mean.push(np.array([4.0]), 20)[0] == 4.0
    assert mean.push(np.array([6.0]), 20)[0] == 5.0
    assert beat_periods(0.0, TS, 30) == 1 and beat_periods(0.5, TS, 30) == 30


def test_rotation_is_the_rigs():
    for e in ((0.3, -0.2, 1.1), (-1.0, 0.7, -2.5)):
        np.testing.assert_allclose(rotation(*e), quat_to_rotmat(euler_to_quat(*e)), atol=1e-12)


@pytest.mark.parametrize("alpha_deg, beta_deg, gamma_deg, yaw_deg",
                         [(5.0, 0.0, 0.0, 0.0), (-3.0, 4.0, 2.0, 40.0), (8.0, -6.0, -5.0, -120.0)])
def test_air_data_signs(alpha_deg, beta_deg, gamma_deg, yaw_deg):
    """Body flying wings level: the nose-up pitch is gamma + alpha, so theta = -(gamma +
    alpha) (positive theta is nose-down); the body velocity relative to the air in the body
    frame is V (cos a cos b, sin b, -sin a cos b)."""
    a, b, gam, psi = (math.radians(x) for x in (alpha_deg, beta_deg, gamma_deg, yaw_deg))
    V = 5.0
    euler = np.array([0.0, -(gam + a), psi])
    v_B = V * np.array([math.cos(a) * math.cos(b), math.sin(b), -math.sin(a) * math.cos(b)])
    v_W = rotation(*euler) @ v_B
    ad = air_data(v_W, euler)
    assert ad.V == pytest.approx(V)
    assert ad.alpha == pytest.approx(a, abs=1e-12)
    assert ad.beta == pytest.approx(b, abs=1e-12)
    if b == 0.0:
        assert ad.gamma == pytest.approx(gam, abs=1e-12)


def test_euler_rates_of_a_level_turn():
    """A coordinated turn at yaw rate psi' and bank phi: body rates (0, psi' sin phi, psi' cos
    phi) give Euler rates (0, 0, psi')."""
    phi, psidot = math.radians(-14.0), 0.5
    om = np.array([0.0, psidot * math.sin(phi), psidot * math.cos(phi)])
    np.testing.assert_allclose(euler_rates(np.array([phi, 0.0, 1.0]), om), [0, 0, psidot],
                               atol=1e-12)


def _on_circle(radius: float, speed: float) -> tuple[PathGuidance, Reference]:
    ref = make_reference(HelixRef(radius_m=radius, omega_radps=speed / radius, climb_mps=0.0,
                                  center_m=(0.0, radius, 0.0), phase_rad=-math.pi / 2))
    g = PathGuidance(GuidanceConfig(), g=G, ts=TS)
    r0 = ref.sample(0.0)
    g.reset(r0.p_W)
    return g, r0


def test_a_left_turn_on_the_path_banks_left_by_the_textbook_angle():
    g, r = _on_circle(10.0, 5.0)
    air = AirData(5.0, 0.0, 0.0, 0.0)
    cmd = g.update(0.0, r.p_W, r.v_W, np.zeros(3), air, np.zeros(3), r)
    assert cmd.bank_rad == pytest.approx(-math.atan(25.0 / (G * 10.0)), rel=1e-12)
    assert cmd.turn_rate_radps == pytest.approx(0.5, rel=1e-12)  # psi' = V / r
    assert cmd.cross_track_m == pytest.approx(0.0, abs=1e-12)
    assert cmd.airspeed_mps == pytest.approx(5.0)


def test_the_path_to_the_left_banks_left():
    g, r = _on_circle(1000.0, 5.0)
    air = AirData(5.0, 0.0, 0.0, 0.0)
    right_of_path = r.p_W - np.array([0.0, 1.0, 0.0])
    cmd = g.update(0.0, right_of_path, r.v_W, np.zeros(3), air, np.zeros(3), r)
    assert cmd.cross_track_m == pytest.approx(1.0, abs=1e-3)
    assert cmd.bank_rad < 0


def test_a_height_step_is_shaped_without_overshoot_within_the_bounds():
    cfg = GuidanceConfig(max_vertical_accel_mps2=1.5, max_climb_mps=1.0)
    g = PathGuidance(cfg, g=G, ts=TS)
    g.reset(np.zeros(3))
    z_prev, rates = 0.0, []
    for _ in range(2000):
        z, zd = g._height(5.0, 0.0, 1.0)
        # the discrete TD with its rate bound may cross by a few micrometres, never more
        assert z <= 5.0 + 1e-4
        rates.append((z - z_prev) / TS)
        z_prev = z
    assert z == pytest.approx(5.0, abs=1e-6)
    assert max(rates) <= 1.0 + 1e-9
    assert max(np.diff(rates)) / TS <= 1.5 + 1e-6


def test_a_climbing_reference_is_shaped_without_lag():
    g = PathGuidance(GuidanceConfig(), g=G, ts=TS)
    g.reset(np.zeros(3))
    for k in range(1500):
        z, zd = g._height(0.25 * k * TS, 0.25, 1.0)
    assert zd == pytest.approx(0.25, abs=1e-9)
    assert z == pytest.approx(0.25 * 1499 * TS, abs=1e-9)


def test_the_climb_limit_bounds_the_shaped_climb_not_the_sink():
    g = PathGuidance(GuidanceConfig(max_climb_mps=1.0), g=G, ts=TS)
    g.reset(np.zeros(3))
    up = [g._height(5.0, 0.0, 0.4)[1] for _ in range(3000)]
    assert max(up) == pytest.approx(0.4, abs=1e-9)
    down = [g._height(-10.0, 0.0, 0.4)[1] for _ in range(3000)]
    assert min(down) == pytest.approx(-1.0, abs=1e-9)


class _ClimbAero:
    """A database whose trim frequency grows linearly with the path angle: f = 6 + 10 gamma."""

    class _T:
        def __init__(self, f):
            self.feasible, self.settings = True, np.array([f, 0.5, 0.5, 0.0, 0.0])

    def trim(self, V, gamma_rad=0.0, amplitude_rad=None, **kw):
        return self._T(6.0 + 10.0 * gamma_rad)


def test_the_climb_limit_is_the_steepest_trim_within_the_frequency_headroom():
    from fwa_mj.control.ornithopter.config import EnergyConfig, LadrcOptionConfig, PitchConfig
    from fwa_mj.control.ornithopter.energy import EnergyControl

    e = EnergyControl(EnergyConfig(climb_headroom=0.75, amplitude_deg=30.0), PitchConfig(),
                      LadrcOptionConfig(), _ClimbAero(), _Limits(), mass_kg=0.5, g=G, ts=TS)
    # f_cap = 3 + 0.75 * 6 = 7.5 Hz -> gamma = 0.15 rad; bisection to 0.35 / 2^8
    assert e.climb_limit(5.0) == pytest.approx(5.0 * math.sin(0.15), abs=5.0 * 0.35 / 256)


class _ElevatorAero:
    """A database whose least-power trim flies 25 deg of amplitude at 28 deg of elevator, and
    every 5 deg more amplitude takes 2 deg of elevator off."""

    class _T:
        def __init__(self, A):
            de = math.radians(28.0 - 2.0 * (math.degrees(A) - 25.0) / 5.0)
            self.feasible, self.settings = True, np.array([6.0, A, A, de, 0.0])

    def trim(self, V, amplitude_rad=None, **kw):
        return self._T(math.radians(25.0) if amplitude_rad is None else amplitude_rad)


def test_the_amplitude_grows_from_the_least_power_one_until_the_elevator_has_headroom():
    from fwa_mj.control.ornithopter.config import EnergyConfig, LadrcOptionConfig, PitchConfig
    from fwa_mj.control.ornithopter.energy import EnergyControl

    e = EnergyControl(EnergyConfig(elevator_headroom=0.81), PitchConfig(), LadrcOptionConfig(),
                      _ElevatorAero(), _Limits(), mass_kg=0.5, g=G, ts=TS)
    # cap 0.81 x 30 = 24.3 deg: 28 - 2 k <= 24.3 at k = 2 steps of 5 deg, so 35 deg
    assert math.degrees(e.amplitude(6.3)) == pytest.approx(35.0)
    roomy = EnergyControl(EnergyConfig(elevator_headroom=1.0), PitchConfig(),
                          LadrcOptionConfig(), _ElevatorAero(), _Limits(), mass_kg=0.5, g=G,
                          ts=TS)
    assert math.degrees(roomy.amplitude(6.3)) == pytest.approx(25.0)  # the least-power one


def test_first_order_observer_finds_a_constant_disturbance():
    eso = FirstOrderEso(5.0, TS)
    y, d = 0.0, 0.8
    for k in range(1000):
        u = math.sin(0.01 * k)
        eso.update(y, u)
        y += TS * (u + d)  # the same Euler step as the observer's
    assert eso.disturbance == pytest.approx(d, abs=1e-6)
    assert eso.z1 == pytest.approx(y, abs=1e-6)  # z1 runs one period ahead (Euler form)


def test_second_order_observer_finds_the_acceleration_it_was_not_told():
    eso = SecondOrderEso(15.0, TS)
    y, yd, f, b0u = 0.0, 0.0, -2.0, 0.5
    for _ in range(2000):
        eso.update(y, b0u)
        y, yd = y + TS * yd, yd + TS * (b0u + f)
    assert eso.z3 == pytest.approx(f, abs=1e-6)


class _Derivs:
    def __init__(self, L_d=3.9, N_d=-2.1, L_r=0.04, N_r=0.142, L_b=0.49, N_b=0.27,
                 Lrr=-0.136, Nrr=-0.068):
        self.d_u = np.zeros((6, 5))
        self.d_u[3, 1], self.d_u[3, 2] = L_d / 2, -L_d / 2
        self.d_u[5, 1], self.d_u[5, 2] = N_d / 2, -N_d / 2
        self.d_u[3, 4], self.d_u[5, 4] = L_r, N_r
        self.d_beta = np.array([0.0, -2.6, 0.0, L_b, 0.0, N_b])
        self.d_omega = np.zeros((6, 3))
        self.d_omega[3] = (-0.30, 0.0, Lrr)
        self.d_omega[5] = (-0.09, 0.0, Nrr)
        self.d_alpha = np.zeros(6)


class _Limits:
    lower = np.array([3.0, math.radians(5), math.radians(5), -math.radians(30), -math.radians(30)])
    upper = np.array([9.0, math.radians(60), math.radians(60), math.radians(30), math.radians(30)])


class _Cmd:
    def __init__(self, bank, turn_rate):
        self.bank_rad, self.turn_rate_radps = bank, turn_rate


class _Energy:
    frequency_hz, amplitude_rad, elevator_trim_rad = 7.0, math.radians(30), 0.0


def _steady_settings(share: float, turn_rate: float) -> tuple[LateralControl, float, float]:
    lat = LateralControl(LateralConfig(rudder_share=share, max_sideslip_deg=20.0,
                                       sideslip_integral_radps=0.0, bank_integral_ratio=0.0),
                         LadrcOptionConfig(), _Limits(), inertia_kgm2=0.015, g=G, ts=TS)
    phi = -math.atan(turn_rate * 5.0 / G)
    omega = np.array([0.0, turn_rate * math.sin(phi), turn_rate * math.cos(phi)])
    for _ in range(2):  # the second period flies the sideslip the first commanded
        delta, rud = lat.update(np.array([phi, 0.0, 0.0]), omega,
                                AirData(5.0, 0.0, lat.beta_cmd, 0.0), _Cmd(phi, turn_rate),
                                _Energy(), _Derivs())
    return lat, delta, rud


def test_a_gentle_turn_flies_without_sideslip_and_balances_the_moments():
    d = _Derivs()
    lat, delta, rud = _steady_settings(0.9, 0.2)
    assert lat.beta_cmd == 0.0
    phi = -math.atan(0.2 * 5.0 / G)
    r, q = 0.2 * math.cos(phi), 0.2 * math.sin(phi)
    # on the bank and the rates the aircraft has, the moments sum to zero
    L = d.d_omega[3, 2] * r + d.d_omega[3, 1] * q + 3.9 * delta + 0.04 * rud
    N = d.d_omega[5, 2] * r + d.d_omega[5, 1] * q - 2.1 * delta + 0.142 * rud
    assert abs(L) < 1e-12 and abs(N) < 1e-12


def test_a_tight_turn_flies_the_sideslip_that_keeps_the_rudder_at_its_share():
    share = 0.5
    lat, delta, rud = _steady_settings(share, 0.5)
    assert lat.beta_cmd > 0  # air from the inside of a left turn: nose-left weathercock
    assert rud == pytest.approx(share * math.radians(30), rel=1e-9)
