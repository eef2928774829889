"""Components (fwa_mj/registry.py): a plant and a controller added from this file alone fly
through simulate and the CLI; every plant flies the resolved (mismatched) aircraft; shipped
data is found from an installed wheel outside the checkout."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import ROOT, make_scenario

from fwa_mj import compute_metrics, simulate
from fwa_mj.cli import main
from fwa_mj.control.base import Command, ControllerContext, Measurement, Reference
from fwa_mj.plants.base import PlantBase, PlantState
from fwa_mj.registry import (
    CONTROLLERS,
    PLANTS,
    ControllerComponent,
    PlantBuild,
    PlantComponent,
    Telemetry,
    register_controller,
    register_plant,
)
from fwa_mj.schema import describe, num, section
from fwa_mj.sim import make_plant

# ------------------------------------------------------------------ a toy plant and controller


@dataclass(frozen=True)
class PointMassConfig:
    drag_per_s: float = num(0.5, "linear drag rate", "1/s", lo=0)


@dataclass(frozen=True)
class PointMassSettings:
    point_mass: PointMassConfig = section(PointMassConfig, "point-mass settings")


class PointMass(PlantBase):
    """m p'' = F_W - m g e_z - m c v, attitude held level (exact per period: velocity ZOH)."""

    def __init__(self, b: PlantBuild):
        sc = b.scenario
        self.control_period_s = sc.control_period_s
        self.m, self.g = b.aircraft.mass_kg, b.aircraft.gravity_mps2
        self.c = sc.plant.point_mass.drag_per_s
        self.lim = np.asarray(sc.plant.limits.force_N, float)
        self.s = PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
        self.F = np.zeros(3)
        self.steps = 0

    def reset(self, state: PlantState) -> None:
        self.s = state.copy()
        self.s.q_WB = np.array([1.0, 0, 0, 0])

    def step(self, t: float, F_B: np.ndarray, M_B: np.ndarray) -> None:
        self.F = np.clip(F_B, -self.lim, self.lim)
        a = self.F / self.m - np.array([0.0, 0.0, self.g])
        h = self.control_period_s
        e = math.exp(-self.c * h)  # v' = a - c v, exactly
        v0 = self.s.v_W
        v1 = a / self.c + (v0 - a / self.c) * e
        self.s.p_W = self.s.p_W + a / self.c * h + (v0 - a / self.c) * (1 - e) / self.c
        self.s.v_W = v1
        self.steps += 1

    def state(self) -> PlantState:
        return self.s.copy()

    def applied(self) -> tuple[np.ndarray, np.ndarray]:
        return self.F.copy(), np.zeros(3)

    def history(self, n: int) -> dict[str, Any]:
        return {"point_mass_steps": np.arange(n)}


@dataclass(frozen=True)
class ToyPdConfig:
    bandwidth_radps: float = num(4.0, "closed-loop bandwidth", "rad/s", lo=0, lo_open=True)


@dataclass(frozen=True)
class ToyPdSettings:
    toy_pd: ToyPdConfig = section(ToyPdConfig, "toy PD settings")


class ToyPd:
    def __init__(self, cfg: ToyPdConfig, ctx: ControllerContext):
        self.w, self.ctx = cfg.bandwidth_radps, ctx

    def reset(self, measurement: Measurement) -> None:
        pass

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        e = reference.p_W - measurement.p_W
        ev = reference.v_W - measurement.v_W
        U = self.w**2 * e + 2 * self.w * ev
        F = self.ctx.mass_kg * (U + np.array([0.0, 0.0, self.ctx.gravity_mps2]))
        return Command(F_B=F, M_B=np.zeros(3), euler_ref=np.zeros(3), U_W=U,
                       telemetry={"error_norm_m": float(np.linalg.norm(e))})


@pytest.fixture
def toys() -> Iterator[None]:
    register_plant(PlantComponent(
        name="point_mass", doc="a point mass with linear drag", settings=PointMassSettings,
        build=PointMass, metrics=lambda res, win: {"point_mass": {"rows": res.n}}),
        replace=True)
    register_controller(ControllerComponent(
        name="toy_pd", doc="a PD on position", settings=ToyPdSettings,
        build=lambda sc, ctx: ToyPd(sc.controller.toy_pd, ctx),
        telemetry=(Telemetry("error_norm_m", unit="m"),)), replace=True)
    yield
    PLANTS.remove("point_mass")
    CONTROLLERS.remove("toy_pd")


TOY = {"plant.kind": "point_mass", "controller.kind": "toy_pd",
       "plant.point_mass.drag_per_s": 0.2, "controller.toy_pd.bandwidth_radps": 5.0}
STEP = {"name": "toy_step", "duration_s": 4.0, "evaluation_start_s": 3.0,
        "reference": {"kind": "step", "target_m": [1.0, 0.0, 0.5], "time_s": 0.5}}


def test_toy_components_fly_through_simulate(toys: None) -> None:
    sc = make_scenario(STEP, TOY)
    assert sc.plant.point_mass.drag_per_s == 0.2 and sc.controller.toy_pd.bandwidth_radps == 5.0
    res = simulate(sc)
    m = compute_metrics(res)
    assert m["status"] == "completed" and m["plant"] == "point_mass"
    # a critically damped PD at 5 rad/s settles in ~1.2 s: 2.5 s after the step it is there
    assert m["position_rmse_m"]["norm"] < 1e-3
    assert m["point_mass"] == {"rows": 400}  # the plant's own metric
    assert m["eso"] is None and m["mpc"] is None  # no LESO, no MPC: null, not missing
    err = res.telemetry["error_norm_m"]  # the declared telemetry, one value per period
    np.testing.assert_allclose(err, np.linalg.norm(res.meas_p - res.p_ref, axis=1), atol=1e-12)
    assert res.extra["point_mass_steps"].shape == (400,)


def test_toy_components_have_keys_checks_and_docs(toys: None) -> None:
    from fwa_mj.config import Scenario
    from fwa_mj.scenario import ConfigError

    keys = [row[0] for row in describe(Scenario)]
    assert "plant.point_mass.drag_per_s" in keys and "controller.toy_pd.bandwidth_radps" in keys
    with pytest.raises(ConfigError) as e:
        make_scenario(STEP, {**TOY, "plant.point_mass.drag_per_s": -1.0})
    assert "plant.point_mass.drag_per_s: expected a finite number >= 0" in str(e.value)
    with pytest.raises(ConfigError) as e:
        make_scenario(STEP, {**TOY, "plant.point_mas.drag_per_s": 1.0})
    assert "did you mean 'point_mass'" in str(e.value)


def test_toy_components_fly_through_the_cli(toys: None, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    import yaml

    f = tmp_path / "toy.yaml"
    doc = {**STEP, "plant": {"kind": "point_mass", "point_mass": {"drag_per_s": 0.2}},
           "controller": {"kind": "toy_pd", "toy_pd": {"bandwidth_radps": 5.0}}}
    f.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    out.mkdir()
    assert main(["validate", str(f)]) == 0
    assert main(["run", str(f), "--out", str(out)]) == 0
    stem = out / "toy_step-point_mass-toy_pd"
    metrics = json.loads(Path(f"{stem}.metrics.json").read_text())
    manifest = json.loads(Path(f"{stem}.manifest.json").read_text())
    assert metrics["status"] == "completed" and metrics["plant"] == "point_mass"
    assert manifest["scenario_resolved"]["plant"]["point_mass"] == {"drag_per_s": 0.2}
    rrd = Path(f"{stem}.rrd")
    assert rrd.stat().st_size > 10_000
    # the manifest flies again to the same numbers
    again = tmp_path / "again"
    again.mkdir()
    assert main(["run", "--from-manifest", f"{stem}.manifest.json", "--out", str(again)]) == 0
    m2 = json.loads((again / "toy_step-point_mass-toy_pd.metrics.json").read_text())
    assert m2["position_rmse_m"] == metrics["position_rmse_m"]
    assert "point_mass" in capsys.readouterr().out


def test_registry_refuses_clashing_or_duplicate_components(toys: None) -> None:
    with pytest.raises(ValueError, match="registered already"):
        register_plant(PlantComponent(name="point_mass", doc="again",
                                      settings=PointMassSettings, build=PointMass))
    with pytest.raises(ValueError, match="taken by the plant 'point_mass'"):
        register_plant(PlantComponent(name="other", doc="same keys",
                                      settings=PointMassSettings, build=PointMass))
    assert PLANTS.names()[:2] == ("reduced", "mujoco")  # built-ins first, whatever the order
    assert CONTROLLERS.names()[:3] == ("ladrc_mpc", "pid", "custom")


# ------------------------------------------------------------------ mismatch on every plant

#: Iz stays Ix + Iy (article Table 1 is planar; no rigid body has Iz > Ix + Iy)
MISMATCH = {"plant.mass_scale": 1.2, "plant.inertia_scale": [1.1, 0.9, 1.0]}
I_TRUE = np.array([0.015 * 1.1, 0.015 * 0.9, 0.030])


def _rest() -> PlantState:
    return PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))


def test_reduced_plant_flies_the_scaled_aircraft() -> None:
    """From rest, one period of a held force: v = (F/m - g) ts; of a held moment about one
    axis (no gyroscopic term then): omega = M/I ts; both exact, with the true m and I."""
    sc = make_scenario(None, MISMATCH)
    plant = make_plant(sc)
    ts, m = sc.control_period_s, 0.6 * 1.2
    plant.reset(_rest())
    F = np.array([1.0, 2.0, 9.0])
    plant.step(0.0, F, np.zeros(3))
    np.testing.assert_allclose(plant.state().v_W, (F / m - [0, 0, 9.8]) * ts, rtol=1e-12)
    for axis in range(3):
        plant.reset(_rest())
        M = np.zeros(3)
        M[axis] = 0.01
        plant.step(0.0, np.zeros(3), M)
        assert plant.state().omega_B[axis] == pytest.approx(0.01 / I_TRUE[axis] * ts, rel=1e-12)


def test_mujoco_plant_is_fitted_to_the_scaled_aircraft() -> None:
    sc = make_scenario(None, {**MISMATCH, "plant.kind": "mujoco",
                              "plant.mujoco.flapping.bias_deg": 0.0})
    plant = make_plant(sc)
    props = plant.mass_properties  # MuJoCo's own composite, from mj_forward at mid-stroke
    assert props.mass_kg == pytest.approx(0.72, rel=1e-9)
    np.testing.assert_allclose(props.inertia_B, np.diag(I_TRUE), rtol=0, atol=1e-9)


def test_mujoco_plant_refuses_an_inertia_no_rigid_body_has() -> None:
    from fwa_mj.scenario import ConfigError

    with pytest.raises(ConfigError) as e:
        make_scenario(None, {"plant.kind": "mujoco", "plant.inertia_scale": [1.0, 1.0, 1.3]})
    assert "plant.inertia_scale: expected" in str(e.value) and "Iz" in str(e.value)


@pytest.mark.parametrize("plant", ["reduced", "mujoco"])
def test_mismatch_changes_the_flight(plant: str) -> None:
    base = {"plant.kind": plant, "duration_s": 4.0}
    nominal = compute_metrics(simulate(make_scenario("paper_spiral_disturbed", base)))
    scaled = compute_metrics(simulate(make_scenario("paper_spiral_disturbed",
                                                    {**base, **MISMATCH})))
    assert nominal["status"] == scaled["status"] == "completed"
    assert scaled["position_rmse_m"]["norm"] != nominal["position_rmse_m"]["norm"]
    assert scaled["control"]["force_rms_N"] > nominal["control"]["force_rms_N"]  # heavier


# ------------------------------------------------------------------ package data


def test_load_scenario_takes_a_shipped_name() -> None:
    sc = make_scenario("paper_spiral")
    assert sc.name == "paper_spiral"
    by_path = make_scenario(ROOT / "scenarios" / "faults" / "outliers.yaml")
    assert make_scenario("faults/outliers") == by_path


@pytest.mark.slow
def test_wheel_ships_models_and_scenarios_and_runs_outside_the_checkout(tmp_path: Path) -> None:
    """The wheel (not the checkout) from an empty folder: shipped scenarios by name, the MJCF
    model found inside the package, on both plants."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                    "-q", "-w", str(wheel_dir), str(ROOT)], check=True, timeout=300)
    (whl,) = wheel_dir.glob("fwa_mj-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert "fwa_mj/_data/models/ornithopter.xml" in names
    assert "fwa_mj/_data/scenarios/paper_spiral_disturbed.yaml" in names
    assert "fwa_mj/_data/scenarios/faults/outliers.yaml" in names
    assert "fwa_mj/_data/scenarios/sweeps/paper_spiral_robustness.yaml" in names
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    empty = tmp_path / "empty"
    empty.mkdir()
    script = (
        "import fwa_mj, sys\n"
        f"assert fwa_mj.__file__.startswith({str(site)!r}), fwa_mj.__file__\n"
        "from fwa_mj import load_scenario\n"
        "from fwa_mj.cli import main\n"
        "assert load_scenario('paper_spiral').name == 'paper_spiral'\n"
        "assert main(['validate', 'paper_spiral']) == 0\n"
        "assert main(['run', 'paper_altitude_step', '--plant', 'mujoco', '--no-record',\n"
        "             '--quiet', '--out', '.']) == 0\n"
        "assert main(['run', 'paper_altitude_step', '--no-record', '--quiet', '--out',\n"
        "             '.']) == 0\n")
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", script], cwd=empty, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert sorted(p.name for p in empty.glob("*.metrics.json")) == [
        "paper_altitude_step-mujoco-ladrc_mpc.metrics.json",
        "paper_altitude_step-reduced-ladrc_mpc.metrics.json"]


def test_module_form_of_the_worked_example_imports_from_the_checkout(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``examples.simple_pd:SimplePd`` (the module form) is found from the working directory,
    as ``python -m`` would find it, and the working directory leaves sys.path again."""
    from fwa_mj.control.custom import load_custom_controller
    from fwa_mj.sim import controller_context

    monkeypatch.chdir(ROOT)
    before = list(sys.path)
    ctrl = load_custom_controller("examples.simple_pd:SimplePd", {"wn": 4.0},
                                  controller_context(make_scenario()))
    assert type(ctrl).__name__ == "SimplePd" and sys.path == before
