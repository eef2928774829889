"""`fwa-mj report` (issue #13.6): static PNG + Markdown summaries of runs, compares, sweeps.

The PNG of a MuJoCo run is opened and checked to be a real figure (size, not blank, many
distinct colours); the report re-flies the run from its manifest, and the re-flown run must
equal the stored metrics (a doctored metrics file is caught and said in the report).
"""

from __future__ import annotations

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
    assert (h, w) == (1400, 1200)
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
