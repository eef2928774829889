"""`fwa-mj report` (issue #13.6): static PNG + Markdown summaries of runs, compares, sweeps.

The PNG of a MuJoCo run is opened and checked to be a real figure (size, not blank, many
distinct colours); the report re-flies the run from its manifest, and the re-flown run must
equal the stored metrics (a doctored metrics file is caught and said in the report).
"""

from __future__ import annotations

import dataclasses
import json
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fwa_mj import cli

plt = pytest.importorskip("matplotlib.pyplot")

HOVER: dict[str, Any] = {"duration_s": 1.0, "evaluation_start_s": 0.5}


def _run(tmp: Path, scenario: str, plant: str, *extra: str) -> Path:
    sc = tmp / f"{scenario}.yaml"
    src = Path(__file__).resolve().parent.parent / "scenarios" / f"{scenario}.yaml"
    text = src.read_text().replace("duration_s: 10.0", "duration_s: 1.0").replace(
        "duration_s: 30.0", "duration_s: 1.0").replace("evaluation_start_s: 2.0",
                                                        "evaluation_start_s: 0.5")
    text = text.replace("models/ornithopter.xml", str(src.parent.parent / "models" /
                                                       "ornithopter.xml"))
    sc.write_text(text)
    assert cli.main(["run", str(sc), "--plant", plant, "--out", str(tmp), "--quiet",
                     "--force", *extra]) == 0
    return tmp / f"{scenario}-{plant}-ladrc_mpc.metrics.json"


def _image(path: Path) -> np.ndarray:
    img = plt.imread(path)
    assert img.ndim == 3
    return np.asarray(img[..., :3])


def test_report_of_a_mujoco_run_is_a_real_figure(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    metrics = _run(tmp_path, "mujoco_hover", "mujoco")
    assert cli.main(["report", str(metrics)]) == 0
    png = tmp_path / "mujoco_hover-mujoco-ladrc_mpc.report.png"
    md = tmp_path / "mujoco_hover-mujoco-ladrc_mpc.report.md"
    assert str(png) in capsys.readouterr().out
    assert png.stat().st_size > 50_000
    img = _image(png)
    h, w, _ = img.shape
    assert (h, w) == (1750, 1200)  # five rows: the actuators below (docs/guides/recordings.md)
    non_white = np.mean(np.any(img < 0.95, axis=2))
    assert 0.05 < non_white < 0.9, non_white  # drawn on, not blank, not a solid fill
    colours = {tuple(c) for c in (img.reshape(-1, 3) * 31).round().astype(int)}
    assert len(colours) > 50
    for colour in ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17)):  # C0, C1, C2
        assert np.any(np.all(np.abs(img - colour) < 0.03, axis=2)), colour
    text = md.read_text()
    assert png.name in text and "the re-flown metrics equal the stored ones" in text
    assert "mujoco_hover" in text and "completed" in text


def test_a_folder_and_a_manifest_name_the_same_run(tmp_path: Path) -> None:
    metrics = _run(tmp_path, "paper_altitude_step", "reduced", "--no-record")
    assert cli.main(["report", str(tmp_path), "--quiet"]) == 0
    png = tmp_path / "paper_altitude_step-reduced-ladrc_mpc.report.png"
    first = _image(png)
    manifest = metrics.with_name(metrics.name.replace("metrics", "manifest"))
    assert cli.main(["report", str(manifest), "--quiet"]) == 0
    np.testing.assert_array_equal(_image(png), first)  # deterministic: same run, same figure


def test_a_doctored_metrics_file_is_caught(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    metrics = _run(tmp_path, "paper_altitude_step", "reduced", "--no-record")
    m = json.loads(metrics.read_text())
    m["position_rmse_m"]["norm"] *= 0.5
    metrics.write_text(json.dumps(m))
    assert cli.main(["report", str(metrics), "--quiet"]) == 0
    assert "differs from the stored" in capsys.readouterr().err
    md = metrics.with_name(metrics.name.replace("metrics.json", "report.md")).read_text()
    assert "position_rmse_m.norm" in md and "differs" in md


def test_bad_inputs_exit_2_naming_the_file(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["report", str(tmp_path / "nope.metrics.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path)]) == 2  # an empty folder
    assert "found no run" in capsys.readouterr().err
    lone = tmp_path / "lone.metrics.json"
    lone.write_text("{}")
    assert cli.main(["report", str(lone)]) == 2
    err = capsys.readouterr().err
    assert "lone.manifest.json" in err and "Traceback" not in err
    junk = tmp_path / "junk.compare.json"
    junk.write_text("[1, 2")
    assert cli.main(["report", str(junk)]) == 2
    assert "junk.compare.json" in capsys.readouterr().err


def test_compare_report_has_an_error_bar_per_controller_and_plant(tmp_path: Path) -> None:
    sc = tmp_path / "short.yaml"
    sc.write_text("name: short\nduration_s: 1.0\nevaluation_start_s: 0.5\n"
                  "reference: {kind: helix}\ninitial: {position_m: [1, 0, 0]}\n")
    code = cli.main(["compare", str(sc), "--plants", "reduced", "--seeds", "2",
                     "--out", str(tmp_path), "--quiet", "--no-record"])
    assert code == 0
    table = tmp_path / "short.compare.json"
    assert cli.main(["report", str(table), "--quiet"]) == 0
    png, md = tmp_path / "short.compare.report.png", tmp_path / "short.compare.report.md"
    img = _image(png)
    assert np.mean(np.any(img < 0.95, axis=2)) > 0.02
    assert "ladrc_mpc" in md.read_text() and png.name in md.read_text()


def test_sweep_report_plots_outcome_against_each_parameter(tmp_path: Path) -> None:
    (tmp_path / "base.yaml").write_text("name: base\nduration_s: 1.0\nevaluation_start_s: 0.5\n"
                                        "reference: {kind: helix}\n"
                                        "initial: {position_m: [1, 0, 0]}\n"
                                        "divergence: {max_position_error_m: 0.5}\n")
    sweep = tmp_path / "tiny.yaml"
    sweep.write_text(textwrap.dedent("""\
        name: tiny
        scenario: base.yaml
        samples: 6
        seed: 1
        parameters:
          - {kind: uniform, key: plant.mass_scale, low: 0.8, high: 3.0}
          - {kind: uniform, key: noise.position_sigma_m, low: 0.0, high: 0.01}
        """))
    assert cli.main(["sweep", str(sweep), "--workers", "1", "--out", str(tmp_path),
                     "--quiet"]) == 0
    assert cli.main(["report", str(tmp_path / "tiny.summary.json"), "--quiet"]) == 0
    png = tmp_path / "tiny.report.png"
    img = _image(png)
    assert img.shape[1] == 900  # one panel per swept parameter, 4.5 in each at 100 dpi
    text = (tmp_path / "tiny.report.md").read_text()
    assert "6 samples" in text and "completed" in text and "diverged" in text  # both kinds
    # the CSV alone gives the same figure
    first = img
    assert cli.main(["report", str(tmp_path / "tiny.csv"), "--quiet"]) == 0
    np.testing.assert_array_equal(_image(png), first)


def test_an_interrupted_run_is_re_flown_to_where_it_stopped(tmp_path: Path) -> None:
    from fwa_mj.jobs import fly_and_write
    from fwa_mj.report import run_report
    from fwa_mj.scenario import load_scenario

    sc = load_scenario("paper_altitude_step", HOVER)
    calls = iter(range(10**6))
    res, metrics, files = fly_and_write(sc, tmp_path, scenario_path=None, inputs=[],
                                        force=False, record=False,
                                        stop=lambda: next(calls) >= 37)
    assert metrics["status"] == "interrupted" and metrics["t_end_s"] == pytest.approx(0.37)
    report = run_report(files.metrics)
    assert report.notes == ()  # the re-flown 37 periods equal the stored metrics
    assert "interrupted" in report.markdown.read_text()


# ------------------------------------------------------------- flapping flight in a run's figure


@pytest.fixture(scope="module")
def flapping_run() -> Any:
    from fwa_mj.scenario import load_scenario
    from fwa_mj.sim import simulate

    root = Path(__file__).resolve().parent.parent
    return simulate(load_scenario(root / "scenarios" / "flapping_cruise.yaml",
                                  {"duration_s": 2.5, "evaluation_start_s": 0.5}))


def _lines(fig: Any) -> dict[str, Any]:
    return {line.get_label(): line for a in fig.axes for line in a.get_lines()}


def test_beat_mean_is_the_trailing_mean_of_the_finite_samples() -> None:
    from fwa_mj.histories import beat_mean

    rng = np.random.default_rng(3)
    x = rng.normal(size=(40, 3))
    x[[5, 6, 20], 1] = np.nan
    n = 7
    want = np.full_like(x, np.nan)
    for k in range(x.shape[0]):  # the definition, a loop: the last n rows, NaN left out
        for j in range(x.shape[1]):
            if np.isfinite(x[k, j]):
                w = x[max(0, k - n + 1): k + 1, j]
                want[k, j] = w[np.isfinite(w)].mean()
    np.testing.assert_allclose(beat_mean(x, n), want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(beat_mean(x[:, 0], n), want[:, 0], rtol=0, atol=1e-12)
    # a sine of exactly one beat's period averages to zero once a whole beat is in
    s = np.sin(2 * np.pi * np.arange(100) / 20)
    assert np.max(np.abs(beat_mean(s, 20)[19:])) < 1e-12


def test_the_beat_is_one_wingbeat_on_the_mujoco_plant_and_none_on_the_reduced() -> None:
    from fwa_mj.report import beat_periods
    from fwa_mj.scenario import load_scenario
    from fwa_mj.sim import simulate

    root = Path(__file__).resolve().parent.parent
    reduced = simulate(load_scenario(root / "scenarios" / "paper_spiral.yaml",
                                     {"duration_s": 0.5, "evaluation_start_s": 0.2}))
    assert beat_periods(reduced) == 0
    wrench = simulate(load_scenario(root / "scenarios" / "mujoco_hover.yaml",
                                    {"duration_s": 0.5, "evaluation_start_s": 0.2}))
    assert beat_periods(wrench) == round(1 / (5.5 * 0.01))  # 18 periods at 5.5 Hz


def test_a_flapping_run_has_its_actuators_with_their_bounds(flapping_run: Any) -> None:
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.report import run_figure

    m = compute_metrics(flapping_run)
    fig = run_figure(flapping_run, m)
    act = flapping_run.extra["actuators"]
    titles = [a.get_title() for a in fig.axes]
    for i, name in enumerate(act["names"]):
        ax = next(a for a in fig.axes if a.get_title().startswith(f"{name} ("))
        scale = 180 / np.pi if act["units"][i] == "rad" else 1.0
        flat = sorted(float(line.get_ydata()[0]) for line in ax.get_lines()
                      if len(set(line.get_ydata())) == 1)
        assert flat == pytest.approx(sorted([act["lower"][i] * scale, act["upper"][i] * scale]))
        share = m["actuation"]["saturation_fraction"][name]
        assert f"at a bound {100 * share:.0f} % of periods" in ax.get_title()
        achieved = next(line for line in ax.get_lines() if line.get_label() == "achieved")
        np.testing.assert_allclose(achieved.get_ydata(), act["achieved"][:, i] * scale)
    assert len(titles) >= 8 + len(act["names"])
    plt.close(fig)


def test_wingbeat_traces_carry_their_beat_mean(flapping_run: Any) -> None:
    from fwa_mj.histories import beat_mean
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.report import beat_periods, run_figure

    fig = run_figure(flapping_run, compute_metrics(flapping_run))
    beat = beat_periods(flapping_run)
    f_mean = np.nanmean(flapping_run.extra["actuators"]["achieved"][:, 0])
    assert beat == round(1 / (f_mean * 0.01))
    line = _lines(fig)["true z (beat mean)"]
    z = flapping_run.disturbance_true[:, 2]
    np.testing.assert_allclose(line.get_ydata(), beat_mean(z, beat))
    # centred: drawn half a beat earlier than the trailing mean's own time
    np.testing.assert_allclose(line.get_xdata(), flapping_run.t - 0.5 * (beat - 1) * 0.01)
    # the mean over a beat takes the wingbeat out: far smaller period-to-period changes
    assert np.nanstd(np.diff(line.get_ydata())) < 0.2 * np.nanstd(np.diff(z))
    plt.close(fig)


def test_the_yaw_reference_is_drawn_on_the_flown_yaws_branch() -> None:
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.report import run_figure
    from fwa_mj.rotations import wrap_angle
    from fwa_mj.scenario import load_scenario
    from fwa_mj.sim import simulate

    root = Path(__file__).resolve().parent.parent
    res = simulate(load_scenario(root / "scenarios" / "paper_spiral.yaml", {"duration_s": 9.0}))
    # a controller may give its yaw reference wrapped to +-180 deg (the LADRC-MPC's is not)
    ref = res.euler_ref.copy()
    ref[:, 2] = wrap_angle(ref[:, 2])
    assert np.nanmax(np.abs(np.diff(ref[:, 2]))) > np.pi
    res = dataclasses.replace(res, euler_ref=ref)
    fig = run_figure(res, compute_metrics(res))
    drawn = np.radians(_lines(fig)["yaw ref"].get_ydata())
    assert np.nanmax(np.abs(np.diff(drawn))) < 0.1
    assert np.nanmax(np.abs(drawn - res.euler[:, 2])[res.t > 2.0]) < 0.1
    plt.close(fig)
