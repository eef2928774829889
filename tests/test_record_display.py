"""What a recording and the CLI show people (issue #13 item 9): titles name only what is drawn
and are short, arrows appear only when the run has them, the reference is dashed so it cannot
z-fight with the flown path, the overview looks down on a flat path, the metrics panel is
narrow, angles are shown in degrees (files keep radians), tables fit 100 columns."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun.blueprint as rrb

from fwa_mj import record
from fwa_mj.columns import METRICS, TERMINAL_WIDTH, wrap_rows
from fwa_mj.metrics import compute_metrics
from fwa_mj.record import blueprint, writer
from fwa_mj.record.writer import yaw_reference_unwrapped
from fwa_mj.scenario import scenario_from_dict
from fwa_mj.sim import ExitStatus, RunResult, simulate
from fwa_mj.summary import summary_table

HELIX: dict[str, Any] = {
    "name": "display_helix", "duration_s": 2.0, "evaluation_start_s": 0.5,
    "initial": {"position_m": [1.0, 0.0, 0.0]},
    "reference": {"kind": "helix", "radius_m": 1.0, "omega_radps": 0.5, "climb_mps": 1.5},
}
FIGURE8: dict[str, Any] = {
    "name": "display_figure8", "duration_s": 4.0, "evaluation_start_s": 0.5,
    "initial": {"position_m": [0.0, 0.0, 1.0]},
    "reference": {"kind": "figure8", "size_m": 1.0, "period_s": 4.0, "center_m": [0, 0, 1]},
}
O1 = {"disturbance": {"force": [{"kind": "sinusoid", "amplitude": [0.3, 0.2, 0.1],
                                 "frequency_hz": 0.5}]}}


def _fly(base: dict[str, Any], **overrides: Any) -> RunResult:
    res = simulate(scenario_from_dict({**base}, "display.yaml", overrides))
    assert res.status is ExitStatus.COMPLETED, res.reason
    return res


@pytest.fixture(scope="module")
def helix() -> RunResult:
    return _fly(HELIX)


@pytest.fixture(scope="module")
def figure8() -> RunResult:
    return _fly(FIGURE8)


def _views(container: Any) -> Iterator[Any]:
    for item in getattr(container, "contents", ()):
        if isinstance(item, rrb.View):
            yield item
        else:
            yield from _views(item)


def test_close_up_title_names_only_the_arrows_drawn(helix: RunResult) -> None:
    assert [a.name for a in blueprint.arrows_drawn(helix)] == ["force"]
    assert blueprint.close_up_title(helix) == "aircraft: force red"
    disturbed = _fly({**HELIX, **O1}, duration_s=1.0)
    assert blueprint.close_up_title(disturbed) == "aircraft: force red, o1 orange"
    # the wind is drawn from what the plant recorded: a run with wind names it
    windy = RunResult(**{**{f: getattr(disturbed, f) for f in disturbed.__dataclass_fields__},
                         "extra": {**disturbed.extra,
                                   "wind_W": np.tile([2.0, 0.0, 0.0], (disturbed.n, 1))}})
    assert blueprint.close_up_title(windy) == "aircraft: force red, o1 orange, wind green"
    calm = RunResult(**{**{f: getattr(disturbed, f) for f in disturbed.__dataclass_fields__},
                        "extra": {**disturbed.extra, "wind_W": np.zeros((disturbed.n, 3))}})
    assert "wind" not in blueprint.close_up_title(calm)


def test_recording_logs_only_the_arrows_its_title_names(helix: RunResult,
                                                        tmp_path: Path) -> None:
    from tests.test_record import Readback

    path = record.write_recording(helix, compute_metrics(helix), tmp_path / "h.rrd")
    rb = Readback(path)
    arrows = {e for e in rb.entities if e.startswith("/world/arrows/")}
    assert arrows == {"/world/arrows/force"}
    assert not any("TransformAxes3D" in c for c in rb.static.column_names)  # no body axes


def test_view_titles_are_short_and_colours_live_in_legends(helix: RunResult) -> None:
    bp = blueprint.build_blueprint(helix)
    views = list(_views(bp.root_container))
    assert len(views) >= 15
    for v in views:
        assert len(str(v.name)) <= 40, v.name
        assert "green" not in str(v.name) or "wind" in str(v.name)


def test_reference_is_dashed_on_the_path() -> None:
    t = np.linspace(0.0, 4 * math.pi, 500)
    path = np.c_[np.cos(t), np.sin(t), 0.2 * t]
    dashes = writer.reference_dashes(path, 40)
    assert len(dashes) == 40 and all(d.shape[0] >= 2 for d in dashes)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    total = float(seg.sum())
    drawn = sum(float(np.linalg.norm(np.diff(d, axis=0), axis=1).sum()) for d in dashes)
    assert drawn == pytest.approx(total / 2, rel=1e-3)  # half dash, half gap
    # every dash end lies on the curve (chord error of 500 points on this helix < 1e-3 m)
    for d in dashes:
        for p in (d[0], d[-1]):
            s = p[2] / 0.2
            np.testing.assert_allclose(p, [math.cos(s), math.sin(s), p[2]], atol=1e-3)
    assert writer.REFERENCE_PATH_RADIUS_PX < writer.FLOWN_PATH_RADIUS_PX


def _elevation_deg(res: RunResult) -> float:
    eye = blueprint.overview_eye(res)
    assert eye is not None
    d = eye[0] - eye[1]
    return math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))


def _half_angle_deg(res: RunResult) -> float:
    """Widest angle between the camera's line of sight and any point of the paths."""
    eye = blueprint.overview_eye(res)
    assert eye is not None
    pos, target = eye
    axis = (target - pos) / np.linalg.norm(target - pos)
    pts = np.vstack([res.p_ref, res.p_W]) - pos
    cos = pts @ axis / np.linalg.norm(pts, axis=1)
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max())


def test_overview_looks_down_on_a_flat_path_and_from_the_side_on_a_tall_one(
        helix: RunResult, figure8: RunResult) -> None:
    flat, tall = _elevation_deg(figure8), _elevation_deg(helix)
    assert flat >= 55.0, flat  # not edge-on: the figure-8's width shows
    assert tall <= 25.0, tall
    for res in (helix, figure8):
        assert _half_angle_deg(res) < 25.0  # the whole flight inside the view


def test_metrics_panel_is_narrow_and_shows_attitude_in_degrees(helix: RunResult) -> None:
    class Sink:
        def log(self, path: str, doc: Any, static: bool) -> None:
            self.text = str(doc.text.as_arrow_array()[0])

    m = compute_metrics(helix)
    sink = Sink()
    writer._log_metrics(sink, m)  # type: ignore[arg-type]
    head = sink.text.split("```json")[0]
    rows = [line for line in head.splitlines() if line.startswith("|")]
    assert max(len(r) for r in rows) <= 60, max(rows, key=len)
    (att,) = [r for r in rows if r.startswith("| attitude RMSE (°)")]
    cells = [c.strip() for c in att.strip("|").split("|")][1:]
    want = [f"{math.degrees(m['attitude_rmse_rad'][a]):.2g}" for a in ("roll", "pitch", "yaw")]
    assert cells == want


def test_cli_summary_in_degrees_within_100_columns(helix: RunResult) -> None:
    m = compute_metrics(helix)
    text = summary_table(m)
    yaw = METRICS["attitude_rmse_yaw_rad"]
    assert yaw.unit == "deg" and yaw.get(m) == m["attitude_rmse_rad"]["yaw"]  # files: rad
    assert f"yaw {math.degrees(m['attitude_rmse_rad']['yaw']):.4g}" in text
    assert "attitude RMSE (deg)" in text
    long = {**m, "status": "diverged", "reason": "tilt 91 deg beyond the bound " * 8}
    lines = summary_table(long).splitlines()
    assert max(len(line) for line in lines) <= TERMINAL_WIDTH
    assert " ".join(" ".join(lines).split()).count("tilt 91 deg") == 8  # wrapped, not cut


def test_wrap_rows_keeps_every_word_under_its_column() -> None:
    rows = [("a", "short"), ("longer label", "word " * 60)]
    lines = wrap_rows(rows, width=50)
    assert all(len(line) <= 50 for line in lines)
    col = lines[0].index("short")
    assert all(line[:col].strip() == "" for line in lines[2:])
    assert " ".join(lines).split().count("word") == 60


def test_a_run_stopped_before_its_first_period_still_records(tmp_path: Path) -> None:
    """A Ctrl-C that lands before the first control period (a loaded machine) gives an empty
    run; its recording is still written, whole (rerun rrd verify accepts it)."""
    from tests.test_record import _verify

    res = simulate(scenario_from_dict(HELIX, "display.yaml"), stop=lambda: True)
    assert res.n == 0 and res.status is ExitStatus.INTERRUPTED
    path = record.write_recording(res, compute_metrics(res), tmp_path / "empty.rrd")
    proc = _verify(path)
    assert proc.returncode == 0, proc.stderr

def test_a_wrapped_yaw_reference_is_drawn_continuous_beside_the_unwrapped_yaw() -> None:
    """A turn's reference wrapped into (-pi, pi] beside the flown yaw, unwrapped and a little
    behind: drawn, the reference is the continuous ramp (no 360 deg sawtooth), on the flown
    yaw's branch, with its NaN kept."""
    t = np.linspace(0.0, 20.0, 2001)
    ramp = 0.4 * t + 2.0 * math.pi  # two turns and more, starting one turn up
    flown = ramp - 0.05
    wrapped = np.angle(np.exp(1j * ramp))
    wrapped[100:110] = np.nan  # a controller without a reference for a moment
    drawn = yaw_reference_unwrapped(flown, wrapped)
    ok = np.isfinite(drawn)
    assert not ok[100:110].any() and ok.sum() == t.size - 10
    np.testing.assert_allclose(drawn[ok], ramp[ok], atol=1e-9)
    assert np.all(np.abs(np.diff(drawn[ok])) < 0.1)


def test_no_reference_stays_none_drawn() -> None:
    out = yaw_reference_unwrapped(np.zeros(5), np.full(5, np.nan))
    assert np.isnan(out).all()
