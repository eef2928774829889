"""`fwa-mj compare` (issue #5 item 1): its table holds exactly the numbers of the single runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from fwa_mj.cli import main
from fwa_mj.compare import COLUMNS

SCEN = Path(__file__).resolve().parent.parent / "scenarios"
TIMING_COLUMNS = {"mpc_median_solve_us"}  # wall-clock: differs between any two runs
TIMING_KEYS = {"wall_s", "realtime_factor", "median_solve_us", "p99_solve_us"}


def _short(tmp_path: Path, name: str, duration_s: float = 3.0) -> Path:
    """A shipped scenario cut to `duration_s` (same name, so the same file names)."""
    text = (SCEN / f"{name}.yaml").read_text()
    assert "duration_s: 30.0" in text
    f = tmp_path / f"{name}.yaml"
    f.write_text(text.replace("duration_s: 30.0", f"duration_s: {duration_s}"))
    return f


def _deterministic(m: object) -> object:
    if isinstance(m, dict):
        return {k: _deterministic(v) for k, v in m.items() if k not in TIMING_KEYS}
    return m


def _dig(m: dict, path: tuple[str, ...]) -> float | None:
    node: object = m
    for k in path:
        node = node.get(k) if isinstance(node, dict) else None
    return None if node is None else float(node)  # type: ignore[arg-type]


def test_compare_table_equals_the_four_single_runs(tmp_path: Path, capsys) -> None:
    scen = _short(tmp_path, "paper_spiral_disturbed")
    a, b = tmp_path / "compare", tmp_path / "single"
    a.mkdir()
    b.mkdir()
    assert main(["compare", str(scen), "--out", str(a), "--no-record"]) == 0
    printed = capsys.readouterr().out
    table = json.loads((a / "paper_spiral_disturbed.compare.json").read_text())
    md = (a / "paper_spiral_disturbed.compare.md").read_text()
    assert md in printed
    assert max(len(line) for line in md.splitlines()) <= 100  # split into tables that fit
    assert md.count("| plant | controller |") >= 2
    combos = [(r["plant"], r["controller"]) for r in table["rows"]]
    assert combos == [("reduced", "ladrc_mpc"), ("reduced", "pid"), ("mujoco", "ladrc_mpc"),
                      ("mujoco", "pid")]
    # the autopilot (a default controller) outputs actuator commands, which neither plant
    # takes as this file configures them: left out, and said so in both tables
    assert [m.split(")")[0] for m in table["left_out"]] == [
        "(plant reduced, controller ornithopter_tecs", "(plant mujoco, controller ornithopter_tecs"]
    assert "Left out (the plant cannot take the controller's output):" in md
    for row in table["rows"]:
        plant, ctrl = row["plant"], row["controller"]
        assert main(["run", str(scen), "--plant", plant, "--controller", ctrl, "--out", str(b),
                     "--no-record", "--quiet"]) == 0
        stem = f"paper_spiral_disturbed-{plant}-{ctrl}"
        single = json.loads((b / f"{stem}.metrics.json").read_text())
        # compare wrote the run's own files under `fwa-mj run`'s names, with the same numbers
        mine = json.loads((a / f"{stem}.metrics.json").read_text())
        assert _deterministic(mine) == _deterministic(single)
        assert row["runs"][0]["metrics_file"] == str(a / f"{stem}.metrics.json")
        assert row["status"] == single["status"] == "completed"
        checked = 0
        for col in COLUMNS:
            key, path = col.name, col.path
            cell = row["values"][key]
            if key in TIMING_COLUMNS:
                assert (cell["mean"] is None) == (ctrl == "pid")
                continue
            assert cell["mean"] == _dig(single, path), (plant, ctrl, key)
            assert cell["std"] is None and cell["n"] == (0 if cell["mean"] is None else 1)
            checked += cell["mean"] is not None
        # every column has a number but the timing column and the MuJoCo plant's actuation
        # columns, null on the reduced plant; in wrench mode no actuator has a rate limit
        actuation = sum(c.path[0] == "actuation" for c in COLUMNS)
        assert checked == len(COLUMNS) - 1 - (actuation if plant == "reduced" else 1)
        assert f"{single['position_rmse_m']['norm']:.4g}" in printed


def test_several_seeds_give_seed_stems_and_mean_std(tmp_path: Path) -> None:
    scen = _short(tmp_path, "paper_spiral_noise", duration_s=2.5)
    out = tmp_path / "o"
    out.mkdir()
    assert main(["compare", str(scen), "--plants", "reduced", "--controllers", "pid",
                 "--seeds", "3", "--out", str(out), "--no-record", "--quiet"]) == 0
    table = json.loads((out / "paper_spiral_noise.compare.json").read_text())
    (row,) = table["rows"]
    assert table["seeds"] == [0, 1, 2] and row["status"] == "3 completed"
    runs = [json.loads((out / f"paper_spiral_noise-reduced-pid-seed{k}.metrics.json")
                       .read_text()) for k in range(3)]
    assert [m["seed"] for m in runs] == [0, 1, 2]
    xs = [m["position_rmse_m"]["norm"] for m in runs]
    assert len(set(xs)) == 3  # the noise differs per seed
    cell = row["values"]["position_rmse_norm_m"]
    mean = sum(xs) / 3
    std = math.sqrt(sum((x - mean) ** 2 for x in xs) / 2)
    assert cell["values"] == xs
    assert cell["mean"] == pytest.approx(mean, rel=1e-12)
    assert cell["std"] == pytest.approx(std, rel=1e-12)
    md = (out / "paper_spiral_noise.compare.md").read_text()
    assert f"{mean:.4g} ± {std:.2g}" in md
    assert not (out / "paper_spiral_noise-reduced-pid.metrics.json").exists()


def test_existing_results_are_refused_before_flying(tmp_path: Path, capsys) -> None:
    scen = _short(tmp_path, "paper_spiral_disturbed", duration_s=2.5)
    out = tmp_path / "o"
    out.mkdir()
    args = ["compare", str(scen), "--plants", "reduced", "--controllers", "pid", "--out",
            str(out), "--no-record", "--quiet"]
    assert main(args) == 0
    before = {p: p.stat().st_mtime_ns for p in out.iterdir()}
    assert main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in out.iterdir()} == before
    assert main([*args, "--force"]) == 0


def test_an_unusable_plant_is_one_clear_error_before_any_run(tmp_path: Path, capsys,
                                                               monkeypatch) -> None:
    import fwa_mj.sim

    real = fwa_mj.sim.make_plant

    def make_plant(sc, disturbance):
        if sc.plant.kind == "mujoco":
            raise ImportError("the MuJoCo plant is not finished")
        return real(sc, disturbance)

    monkeypatch.setattr(fwa_mj.sim, "make_plant", make_plant)
    scen = _short(tmp_path, "paper_spiral_disturbed", duration_s=2.5)
    out = tmp_path / "o"
    out.mkdir()
    assert main(["compare", str(scen), "--out", str(out), "--no-record"]) == 2
    err = capsys.readouterr().err
    assert "plant.kind" in err and "mujoco plant cannot be built" in err
    assert "--plants reduced" in err and str(scen) in err
    assert list(out.iterdir()) == []


def test_bad_scenario_and_bad_lists_exit_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration_s: 1.0\nreference: {kind: helix}\ncontroler: {kind: pid}\n")
    out = tmp_path / "o"
    out.mkdir()
    assert main(["compare", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "did you mean 'controller'" in err
    assert err.count("controler") == 1  # reported once, not once per combination
    with pytest.raises(SystemExit) as exc:
        main(["compare", str(bad), "--plants", "reduced,xplane"])
    assert exc.value.code == 2
    assert list(out.iterdir()) == []


def test_variants_fly_the_mujoco_plant_in_each_actuation_mode(tmp_path: Path) -> None:
    from fwa_mj.compare import plan_compare, run_compare

    f = tmp_path / "hover.yaml"
    grid = ("    allocation:\n      cache_dir: " + str(tmp_path / "maps") + "\n"
            "      airspeed_points: 2\n      frequency_points: 2\n      amplitude_points: 2\n"
            "      deflection_points: 3\n")
    text = (SCEN / "mujoco_hover.yaml").read_text().replace(
        "duration_s: 10.0", "duration_s: 0.2").replace(
        "evaluation_start_s: 2.0", "evaluation_start_s: 0.0").replace(
        "    integrator: RK4\n", "    integrator: RK4\n" + grid, 1)
    f.write_text(text)
    plain = plan_compare(f, ["ladrc_mpc"], ["reduced", "mujoco"], None)
    assert [r.plant for r in plain] == ["reduced", "mujoco"]
    plan = plan_compare(f, ["ladrc_mpc"], ["reduced", "mujoco"], None, variants=True)
    assert [r.plant for r in plan] == ["reduced", "mujoco-wrench", "mujoco-flapping"]
    assert [r.scenario.plant.mujoco.actuation for r in plan[1:]] == ["wrench", "flapping"]
    assert len({r.stem for r in plan}) == 3
    out = tmp_path / "o"
    out.mkdir()
    res = run_compare(f, out, controllers=["ladrc_mpc"], plants=["mujoco"], variants=True,
                      record=False)
    rows = json.loads(res.files[0].read_text())
    text = json.dumps(rows)
    assert "mujoco-wrench" in text and "mujoco-flapping" in text
    wrench = json.loads((out / "mujoco_hover-mujoco-wrench-ladrc_mpc.metrics.json").read_text())
    flap = json.loads((out / "mujoco_hover-mujoco-flapping-ladrc_mpc.metrics.json").read_text())
    assert wrench["actuation"]["mode"] == "wrench" and flap["actuation"]["mode"] == "flapping"
    # one set of keys in both modes: the motors' and the flapping settings' (null if absent)
    assert wrench["actuation"].keys() == flap["actuation"].keys()
    assert wrench["actuation"]["saturation_fraction"]["frequency"] is None
    assert flap["actuation"]["saturation_fraction"]["force_z"] is None
    # the table says which overrides each variant row flew (the actuation axis)
    assert rows["variants"] == {"mujoco-wrench": {"plant.mujoco.actuation": "wrench"},
                                "mujoco-flapping": {"plant.mujoco.actuation": "flapping"}}
    assert "- `mujoco-flapping`: `plant.mujoco.actuation: flapping`" in res.markdown


def test_default_compare_of_a_flapping_scenario_flies_the_autopilot_and_the_ladrc_mpc() -> None:
    """The defaults fly every pair the loader accepts: the autopilot on the MuJoCo plant's
    flapping mode beside the wrench controllers; its reduced-plant pair is left out, said."""
    from fwa_mj.compare import default_controllers, default_plants, plan_compare

    left_out: list = []
    plan = plan_compare(SCEN / "flapping_cruise.yaml", default_controllers(), default_plants(),
                        None, left_out=left_out)
    pairs = [(r.plant, r.controller) for r in plan]
    assert ("mujoco", "ornithopter_tecs") in pairs and ("mujoco", "ladrc_mpc") in pairs
    assert ("reduced", "ornithopter_tecs") not in pairs
    assert [i.message.split(")")[0] for i in left_out] == [
        "(plant reduced, controller ornithopter_tecs"]
    assert [i.path for i in left_out] == ["controller.kind"]


def test_a_compare_where_nothing_can_fly_is_bad_input(capsys) -> None:
    args = ["compare", str(SCEN / "paper_spiral_disturbed.yaml"), "--controllers",
            "ornithopter_tecs", "--no-record", "--quiet"]
    assert main(args) == 2
    assert "takes a body wrench (F_B, M_B) only" in capsys.readouterr().err
