"""`fwa-mj sweep` (issue #5 item 2): deterministic whatever runs it, failures are rows,
interruptions keep what finished, bad sweep files are exit 2 naming the key."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fwa_mj.cli import main
from fwa_mj.sweep import (
    SchedulerError,
    load_sweep,
    run_sweep,
    sample_scenario,
    sample_values,
)
from fwa_mj.sweep.summary import csv_text

SCEN = Path(__file__).resolve().parent.parent / "scenarios"
REPO = SCEN.parent

SWEEP = """\
name: {name}
scenario: base.yaml
duration_s: {duration}
overrides: {{evaluation_start_s: 0.5}}
samples: {samples}
seed: 11
parameters:
  - {{kind: uniform, key: plant.mass_scale, low: 0.8, high: 1.25}}
  - {{kind: normal, key: noise.position_sigma_m, mean: 0.002, std: 0.002, clip_low: 0.0}}
  - {{kind: uniform, key: "disturbance.force[0].amplitude", apply: scale, name: o1_scale,
     low: 0.0, high: 3.0}}
  - {{kind: uniform, key: "plant.inertia_scale[2]", low: 0.7, high: 1.4}}
"""


def _setup(tmp_path: Path, text: str) -> Path:
    (tmp_path / "base.yaml").write_text((SCEN / "paper_spiral_disturbed.yaml").read_text())
    f = tmp_path / "study.yaml"
    f.write_text(text)
    return f


def _sweep(tmp_path: Path, samples: int = 40, duration: float = 1.0, name: str = "study",
           extra: str = "") -> Path:
    return _setup(tmp_path, SWEEP.format(name=name, samples=samples, duration=duration) + extra)


def _out(tmp_path: Path, name: str) -> Path:
    out = tmp_path / name
    out.mkdir()
    return out


# ------------------------------------------------------------------------- determinism


def test_sampling_is_a_pure_function_of_seed_and_index(tmp_path: Path) -> None:
    study = load_sweep(_sweep(tmp_path, samples=40))
    (tmp_path / "small").mkdir()
    small = load_sweep(_sweep(tmp_path / "small", samples=5))
    # sample i's SeedSequence is the i-th spawned child of SeedSequence(seed)
    children = np.random.SeedSequence(11).spawn(40)
    from fwa_mj.sweep import _sample_seqs

    for i in (0, 7, 39):
        draws, run = _sample_seqs(study, i)
        expected = children[i].spawn(2)
        assert np.array_equal(draws.generate_state(4), expected[0].generate_state(4))
        assert np.array_equal(run.generate_state(4), expected[1].generate_state(4))
    # the number of samples (or workers, or order) never changes what sample i is
    assert [sample_values(study, i) for i in range(5)] == [sample_values(small, i)
                                                           for i in range(5)]
    seeds = {sample_values(study, i)[0] for i in range(40)}
    assert len(seeds) == 40 and all(0 <= s < 2**32 for s in seeds)
    # the global RNG is not touched
    before = np.random.get_state()[1].copy()  # noqa: NPY002 - the legacy global RNG itself
    sample_values(study, 3)
    sample_scenario(study, 3)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_parameters_land_where_their_keys_say(tmp_path: Path) -> None:
    study = load_sweep(_sweep(tmp_path, samples=3))
    base = study.base
    seed, values = sample_values(study, 2)
    sc = sample_scenario(study, 2)
    assert sc.seed == seed and sc.name == "study-sample2" and sc.duration_s == 1.0
    assert sc.plant.mass_scale == values["plant.mass_scale"]
    assert sc.noise.position_sigma_m == (values["noise.position_sigma_m"],) * 3  # broadcast
    assert values["noise.position_sigma_m"] >= 0.0
    amp0 = np.array(base.disturbance.force[0].amplitude)
    np.testing.assert_allclose(sc.disturbance.force[0].amplitude, amp0 * values["o1_scale"],
                               rtol=1e-15)
    assert sc.disturbance.torque == base.disturbance.torque
    assert sc.plant.inertia_scale == (1.0, 1.0, values["plant.inertia_scale[2]"])


def test_dotted_overrides_reach_list_items() -> None:
    from fwa_mj.scenario import ConfigError, load_scenario

    path = SCEN / "paper_spiral_disturbed.yaml"
    sc = load_scenario(path, {"disturbance.force[0].amplitude": [1.0, 2.0, 3.0],
                              "disturbance.torque[0].amplitude[1]": 0.5})
    assert sc.disturbance.force[0].amplitude == (1.0, 2.0, 3.0)
    assert sc.disturbance.torque[0].amplitude == (0.03, 0.5, 0.01)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path, {"disturbance.force[1].amplitude": 1.0, "plant.mass_scal": 2.0,
                             "disturbance.force[0]x": 1.0})
    text = str(exc.value)
    assert "disturbance.force[1].amplitude: index [1] names no item: the scenario has a " \
           "list of 1 there" in text
    assert "disturbance.force[0]x: malformed key" in text
    assert "plant.mass_scal: unknown key (did you mean 'mass_scale'?)" in text  # all at once


def test_csv_is_byte_identical_for_1_and_2_workers_and_dask(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    f = _sweep(tmp_path, samples=40, duration=1.0)
    study = load_sweep(f)
    one = run_sweep(study, _out(tmp_path, "w1"), workers=1)
    two = run_sweep(study, _out(tmp_path, "w2"), workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        code = main(["sweep", str(f), "--scheduler", cluster.scheduler_address, "--out",
                     str(_out(tmp_path, "dask")), "--quiet"])
    assert code == 0
    assert one.complete and two.complete
    assert one.timing["backend"] == "in-process" and two.timing["backend"] == "processes"
    texts = [(tmp_path / d / "study.csv").read_bytes() for d in ("w1", "w2", "dask")]
    assert texts[0] == texts[1] == texts[2]
    rows = list(csv.DictReader(texts[0].decode().splitlines()))
    assert [int(r["sample"]) for r in rows] == list(range(40))
    assert {r["status"] for r in rows} == {"completed"}
    assert len({r["position_rmse_m"] for r in rows}) == 40  # the parameters matter
    assert not any("wall" in c or "solve_us" in c for c in rows[0])
    summary = json.loads((tmp_path / "dask" / "study.summary.json").read_text())
    assert summary["timing"]["backend"].startswith("dask")
    assert summary["success"]["rate"] == 1.0
    assert summary["failure_dependence"]["note"] == "no failures"
    md = (tmp_path / "dask" / "study.summary.md").read_text()
    assert "No failures." in md
    # fits 100 columns, but for the refly commands (their paths are as long as they are)
    assert max(len(line) for line in md.splitlines() if "refly" not in line) <= 100
    assert "refly: `fwa-mj sweep" in md


# ------------------------------------------------------------------------------ failures


def test_impossible_mass_gives_diverged_rows_and_names_mass_scale(tmp_path: Path,
                                                                   capsys) -> None:
    text = SWEEP.format(name="heavy", samples=16, duration=2.0).replace(
        "low: 0.8, high: 1.25", "low: 1.0, high: 5.0").replace(
        "overrides: {evaluation_start_s: 0.5}",
        "overrides: {evaluation_start_s: 0.5, divergence.max_position_error_m: 2.0}")
    f = _setup(tmp_path, text)
    out = _out(tmp_path, "o")
    assert main(["sweep", str(f), "--out", str(out), "--workers", "1"]) == 0  # a result
    captured = capsys.readouterr()
    printed = captured.out
    bar = captured.err.splitlines()  # not a terminal: one line per 10 %
    assert bar[0].startswith("heavy [") and "0/16 (0 %), 0 failed, estimating" in bar[0]
    assert "16/16 (100 %)" in bar[-1] and " failed, " in bar[-1] and " left" in bar[-1]
    rows = list(csv.DictReader((out / "heavy.csv").read_text().splitlines()))
    diverged = [r for r in rows if r["status"] == "diverged"]
    assert 0 < len(diverged) < len(rows)
    for r in diverged:
        assert "beyond the bound 2 m" in r["reason"] and r["success"] == "false"
        assert float(r["t_end_s"]) < 2.0
    heavy = min(float(r["plant.mass_scale"]) for r in diverged)
    light_ok = max(float(r["plant.mass_scale"]) for r in rows if r["status"] == "completed")
    assert heavy > 1.5 and light_ok < 3.5  # weight 0.6 g m_scale against |F| <= 15 N
    s = json.loads((out / "heavy.summary.json").read_text())
    fd = s["failure_dependence"]
    assert fd["strongest"] == "plant.mass_scale"
    top = fd["parameters"][0]
    assert top["direction"] == "failures at high values" and top["auc"] > 0.9
    assert s["counts"]["diverged"] == len(diverged)
    assert s["success"]["rate"] == pytest.approx(1 - len(diverged) / 16)
    worst = s["worst_failures"][0]
    assert worst["command"] == f"fwa-mj sweep {f} --out {out} --sample {worst['sample']}"
    assert "plant.mass_scale" in printed and "failures at high values" in printed


def test_invalid_parameters_are_rows_with_the_loader_reason(tmp_path: Path) -> None:
    text = SWEEP.format(name="w0", samples=1, duration=1.0) + (
        "  - {kind: grid, key: controller.ladrc.w0_radps, values: [40, 60, 90]}\n")
    study = load_sweep(_setup(tmp_path, text))
    outcome = run_sweep(study, _out(tmp_path, "o"), workers=1)
    assert outcome.complete
    by_w0 = {r["params"]["controller.ladrc.w0_radps"]: r for r in outcome.rows}
    assert by_w0[40]["status"] == by_w0[60]["status"] == "completed"
    bad = by_w0[90]
    assert bad["status"] == "invalid" and bad["position_rmse_m"] is None
    assert bad["reason"].startswith("controller.ladrc.w0_radps: expected a nominal discrete "
                                    "closed loop with spectral radius < 1")
    fd = outcome.summary["failure_dependence"]  # type: ignore[index]
    assert fd["strongest"] == "controller.ladrc.w0_radps"


def test_refly_one_sample_gives_the_row_of_the_sweep(tmp_path: Path, capsys) -> None:
    f = _sweep(tmp_path, samples=4, duration=1.0)
    out = _out(tmp_path, "o")
    assert main(["sweep", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    row = next(csv.DictReader((out / "study.csv").read_text().splitlines()))
    assert main(["sweep", str(f), "--out", str(out), "--sample", "0", "--no-record"]) == 0
    assert "plant.mass_scale = " in capsys.readouterr().out
    m = json.loads((out / "study-sample0-reduced-ladrc_mpc.metrics.json").read_text())
    assert repr(m["position_rmse_m"]["norm"]) == row["position_rmse_m"]
    assert repr(m["control"]["force_rms_N"]) == row["force_rms_N"]
    assert m["seed"] == int(row["seed"])
    manifest = json.loads((out / "study-sample0-reduced-ladrc_mpc.manifest.json").read_text())
    assert manifest["scenario_resolved"]["plant"]["mass_scale"] == float(
        row["plant.mass_scale"])
    assert main(["sweep", str(f), "--out", str(out), "--sample", "4"]) == 2


# ------------------------------------------------------------------- interrupt and resume


def test_stop_keeps_finished_rows_and_resume_gives_the_same_csv(tmp_path: Path) -> None:
    f = _sweep(tmp_path, samples=12, duration=1.0)
    study = load_sweep(f)
    run_sweep(study, _out(tmp_path, "full"), workers=1)
    out = _out(tmp_path, "cut")
    landed: list[int] = []
    part = run_sweep(study, out, workers=1, stop=lambda: bool(landed) and landed[-1] >= 5,
                     progress=lambda done, total, failed, eta: landed.append(done))
    assert not part.complete and len(part.rows) == 5
    assert not (out / "study.csv").exists() and not (out / "study.summary.json").exists()
    journal = (out / "study.rows.jsonl").read_text().splitlines()
    assert len(journal) == 1 + 5
    # a line cut short by a kill is ignored (that sample flies again)
    with open(out / "study.rows.jsonl", "a") as fh:
        fh.write(journal[3][:40])
    with pytest.raises(Exception, match="--force"):
        run_sweep(study, out, workers=1)  # results exist: refused without --resume
    done = run_sweep(study, out, workers=2, resume=True)
    assert done.complete and done.timing["resumed_rows"] == 5
    assert done.timing["samples_flown"] == 7
    assert (out / "study.csv").read_bytes() == (tmp_path / "full" / "study.csv").read_bytes()


def test_ctrl_c_on_a_process_pool_sweep_keeps_rows_and_resumes(tmp_path: Path) -> None:
    f = _sweep(tmp_path, samples=24, duration=2.0)
    out = _out(tmp_path, "o")
    journal = out / "study.rows.jsonl"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "fwa_mj.cli", "sweep", str(f), "--out",
                             str(out), "--workers", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and len(journal.read_text().splitlines()) >= 1 + 3:
                break
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: parent and workers
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    kept = len(journal.read_text().splitlines()) - 1
    assert 3 <= kept < 24
    assert "--resume" in err and not (out / "study.csv").exists()
    assert main(["sweep", str(f), "--out", str(out), "--resume", "--workers", "1",
                 "--quiet"]) == 0
    full = _out(tmp_path, "full")
    assert main(["sweep", str(f), "--out", str(full), "--workers", "1", "--quiet"]) == 0
    assert (out / "study.csv").read_bytes() == (full / "study.csv").read_bytes()


def test_existing_results_need_resume_or_force(tmp_path: Path, capsys) -> None:
    f = _sweep(tmp_path, samples=2, duration=1.0)
    out = _out(tmp_path, "o")
    args = ["sweep", str(f), "--out", str(out), "--workers", "1", "--quiet"]
    assert main(args) == 0
    assert main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0
    assert main([*args, "--resume"]) == 0  # nothing left to fly: rewrites CSV and summary
    # another definition of the sweep cannot resume this journal
    f.write_text(f.read_text().replace("seed: 11", "seed: 12"))
    assert main([*args, "--resume"]) == 2
    assert "another definition" in capsys.readouterr().err


CRASHER = """\
import os

import numpy as np

from fwa_mj.control.base import Command


class Crasher:
    \"\"\"Hovers on a constant force; with params.crash it kills its process at t = 0.1 s.\"\"\"

    def __init__(self, params, ctx):
        self.crash, self.ctx = bool(params["crash"]), ctx

    def reset(self, measurement):
        pass

    def update(self, t, measurement, reference):
        if self.crash and t >= 0.1:
            os._exit(3)  # as a segfault in native code would
        F = np.array([0.0, 0.0, self.ctx.mass_kg * self.ctx.gravity_mps2])
        return Command(F_B=F, M_B=np.zeros(3))
"""


def test_a_sample_that_kills_its_worker_is_an_error_row(tmp_path: Path) -> None:
    (tmp_path / "crasher.py").write_text(CRASHER)
    (tmp_path / "base.yaml").write_text(
        "name: crash\nduration_s: 0.5\nevaluation_start_s: 0.2\nreference: {kind: helix}\n"
        "controller: {kind: custom, entry: 'crasher.py:Crasher', params: {crash: false}}\n")
    f = tmp_path / "crash.yaml"
    f.write_text("scenario: base.yaml\nparameters:\n  - {kind: grid, key: "
                 "controller.params.crash, values: [false, true, false]}\n")
    outcome = run_sweep(load_sweep(f), _out(tmp_path, "o"), workers=2)
    assert outcome.complete
    assert [r["status"] for r in outcome.rows] == ["completed", "error", "completed"], [
        (r["status"], r["reason"]) for r in outcome.rows]
    assert "died flying this sample, twice" in outcome.rows[1]["reason"]


def _stdin_sweep(f: Path, out: Path, start_method: str | None) -> str:
    return (f"import sys\nimport fwa_mj.sweep.execute as ex\nex.START_METHOD = {start_method!r}\n"
            f"from fwa_mj.cli import main\nsys.exit(main(['sweep', {str(f)!r}, "
            f"'--out', {str(out)!r}, '--workers', '2', '--quiet']))\n")


def test_workers_that_cannot_start_are_one_clear_error(tmp_path: Path) -> None:
    f = _sweep(tmp_path, samples=4, duration=1.0)
    out = _out(tmp_path, "o")
    # code read from stdin: spawned workers cannot import the main module and die at once
    # (spawn is what a sweep uses off Linux or beside threads; forked workers need no import)
    script = _stdin_sweep(f, out, "spawn")
    proc = subprocess.run([sys.executable, "-"], input=script, capture_output=True, text=True,
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO)},
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "die before flying any sample" in proc.stderr and "--workers 1" in proc.stderr
    assert not (out / "study.csv").exists()


def test_forked_workers_fly_a_sweep_started_from_stdin(tmp_path: Path) -> None:
    """Forked from the warmed-up parent (the default on Linux), the workers import nothing, so
    the main module need not be importable: the sweep that spawned workers refuse completes,
    with the rows an in-process sweep gives."""
    if not sys.platform.startswith("linux"):
        pytest.skip("workers are spawned off Linux")
    f = _sweep(tmp_path, samples=4, duration=1.0)
    out = _out(tmp_path, "o")
    # the default choice (START_METHOD None) in a fresh process: fork
    proc = subprocess.run([sys.executable, "-"], input=_stdin_sweep(f, out, None),
                          capture_output=True, text=True, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=120)
    assert proc.returncode == 0, proc.stderr
    one = run_sweep(load_sweep(f), _out(tmp_path, "one"), workers=1)
    assert (out / "study.csv").read_text() == csv_text(one.study, one.rows)


def test_missing_dask_says_how_to_install_it(tmp_path: Path, monkeypatch, capsys) -> None:
    study = load_sweep(_sweep(tmp_path, samples=2))
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(SchedulerError, match=r"pip install 'fwa-mj\[dask\]'"):
        run_sweep(study, _out(tmp_path, "o"), scheduler="tcp://127.0.0.1:8786")
    assert main(["sweep", str(tmp_path / "study.yaml"), "--out", str(_out(tmp_path, "p")),
                 "--scheduler", "tcp://127.0.0.1:8786", "--force"]) == 2
    assert "fwa-mj[dask]" in capsys.readouterr().err


# ---------------------------------------------------------------------------- bad input

GOOD = """\
scenario: base.yaml
duration_s: 1.0
overrides: {evaluation_start_s: 0.5}
samples: 4
seed: 1
parameters:
"""
P = "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n"

BAD = {
    # name: (sweep text, words the message must contain)
    "misspelt parameter key": (GOOD + P.replace("mass_scale", "mas_scale"),
                               ["parameters[0].key", "did you mean 'plant.mass_scale'"]),
    "key without its section": (GOOD + P.replace("plant.mass_scale", "mass_scale"),
                                ["parameters[0].key", "did you mean 'plant.mass_scale'"]),
    "low above high": (GOOD + P.replace("low: 0.9", "low: 2.0"),
                       ["parameters[0].high", "expected a value >= low = 2"]),
    "missing key": (GOOD + "  - {kind: uniform, low: 0, high: 1}\n",
                    ["parameters[0].key", "expected a value, got nothing"]),
    "unknown kind": (GOOD + P.replace("uniform", "lognormal"),
                     ["parameters[0].kind", "lognormal"]),
    "grid nan": (GOOD + "  - {kind: grid, key: plant.mass_scale, values: [1.0, .nan]}\n",
                 ["parameters[0].values[1]", ".nan"]),
    "grid empty": (GOOD + "  - {kind: grid, key: plant.mass_scale, values: []}\n",
                   ["parameters[0].values", "non-empty list"]),
    "negative std": (GOOD + "  - {kind: normal, key: plant.mass_scale, mean: 1, std: -1}\n",
                     ["parameters[0].std", ">= 0"]),
    "no such base": (GOOD.replace("base.yaml", "nope.yaml") + P, ["scenario", "nope.yaml"]),
    "misspelt top key": (GOOD.replace("samples:", "sample:") + P,
                         ["sample", "did you mean 'samples'"]),
    "draw on a whole-number key": (GOOD + P.replace("plant.mass_scale", "controller.mpc.Np"),
                                   ["parameters[0].key", "kind: grid"]),
    "draw on a name": (GOOD + P.replace("plant.mass_scale", "plant.kind"),
                       ["parameters[0].key", "a number or a list of numbers"]),
    "index past the list": (GOOD + P.replace("plant.mass_scale",
                                             "\"disturbance.force[3].amplitude\""),
                            ["parameters[0].key", "disturbance.force[3].amplitude"]),
    "vector that does not broadcast": (GOOD + P.replace("plant.mass_scale",
                                                        "aircraft.inertia_kgm2"),
                                       ["parameters[0].key", "aircraft.inertia_kgm2[0]"]),
    "scale of a string": (GOOD + "  - {kind: grid, key: controller.kind, apply: scale, "
                                 "values: [1, 2]}\n", ["parameters[0].key", "the string"]),
    "bad plant": (GOOD.replace("seed: 1", "seed: 1\nplant: xplane") + P,
                  ["plant", "xplane", "reduced, mujoco"]),
    "duration below the metrics window": (GOOD.replace("duration_s: 1.0", "duration_s: 0.2")
                                          + P, ["overrides", "evaluation_start_s",
                                                "duration_s = 0.2"]),
    "zero samples": (GOOD.replace("samples: 4", "samples: 0") + P, ["samples", ">= 1"]),
    "same key twice": (GOOD + P + P, ["parameters[1].name", "twice"]),
    "seed is the sweep's": (GOOD + P.replace("plant.mass_scale", "seed"),
                            ["parameters[0].key", "cannot be varied"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweep_file_is_exit_2_naming_file_and_key(case: str, tmp_path: Path,
                                                      capsys) -> None:
    text, words = BAD[case]
    f = _setup(tmp_path, text)
    out = _out(tmp_path, "o")
    assert main(["sweep", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(f) in err, err
    for w in words:
        assert w in err, (w, err)
    assert list(out.iterdir()) == []


def test_every_problem_of_a_sweep_file_at_once(tmp_path: Path, capsys) -> None:
    text = GOOD.replace("samples:", "sample:") + P.replace("low: 0.9", "low: 2.0") + (
        "  - {kind: grid, key: plant.mass_scale, values: [.inf]}\n") + P.replace(
        "plant.mass_scale", "plant.mas_scale")
    f = _setup(tmp_path, text)
    assert main(["sweep", str(f), "--out", str(_out(tmp_path, "o"))]) == 2
    err = capsys.readouterr().err
    for where in ("sample:", "parameters[0].high:", "parameters[1].values[0]:",
                  "parameters[2].key: expected a key of the base scenario"):
        assert f"{f}: {where}" in err, err
    assert "did you mean 'plant.mass_scale'" in err


# ----------------------------------------------------------- summary: refly, order, columns


def test_worst_failures_print_the_end_time_they_are_sorted_by(tmp_path: Path) -> None:
    text = SWEEP.format(name="heavy", samples=12, duration=2.0).replace(
        "low: 0.8, high: 1.25", "low: 2.0, high: 5.0").replace(
        "overrides: {evaluation_start_s: 0.5}",
        "overrides: {evaluation_start_s: 0.5, divergence.max_position_error_m: 2.0}")
    outcome = run_sweep(load_sweep(_setup(tmp_path, text)), _out(tmp_path, "o"), workers=1)
    s = outcome.summary
    assert s is not None
    worst = [w for w in s["worst_failures"] if w["status"] == "diverged"]
    assert len(worst) >= 2
    ends = [w["t_end_s"] for w in worst]
    assert ends == sorted(ends)  # the earliest end first
    from fwa_mj.sweep.summary import summary_markdown

    md = summary_markdown(s)
    assert "the earliest end" in md
    for w in worst:
        assert f"sample {w['sample']}: diverged, ended at t = {w['t_end_s']:.4g} s" in md


def test_a_sweep_of_custom_code_reflies_with_allow_code(tmp_path: Path, capsys) -> None:
    (tmp_path / "base.yaml").write_text(
        (SCEN / "custom_controller.yaml").read_text().replace(
            "../examples/simple_pd.py", str(REPO / "examples" / "simple_pd.py")))
    f = tmp_path / "study.yaml"
    f.write_text("name: code\nscenario: base.yaml\nduration_s: 1.0\n"
                 "overrides: {evaluation_start_s: 0.5}\nsamples: 2\nseed: 3\nparameters:\n"
                 "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n")
    out = _out(tmp_path, "o")
    assert main(["sweep", str(f), "--out", str(out), "--workers", "1", "--quiet",
                 "--allow-code"]) == 0
    s = json.loads((out / "code.summary.json").read_text())
    command = s["worst_completed"][0]["command"]
    assert command.endswith(" --allow-code")
    argv = command.split()[1:] + ["--no-record", "--quiet"]  # the refly, as printed
    assert main(argv) == 0


def test_the_sweep_csv_carries_the_actuation_columns(tmp_path: Path) -> None:
    text = ("name: wings\nscenario: base.yaml\nplant: mujoco\nduration_s: 0.6\n"
            "overrides: {evaluation_start_s: 0.3}\nsamples: 2\nseed: 3\nparameters:\n"
            "  - {kind: uniform, key: plant.mass_scale, low: 0.9, high: 1.1}\n")
    out = _out(tmp_path, "o")
    assert run_sweep(load_sweep(_setup(tmp_path, text)), out, workers=1).complete
    rows = list(csv.DictReader((out / "wings.csv").read_text().splitlines()))
    for r in rows:
        assert r["status"] == "completed"
        assert 0.0 <= float(r["actuator_saturation_max_fraction"]) <= 1.0
        assert r["actuator_saturation_max_actuator"].startswith(("force_", "moment_"))
        assert float(r["wing_power_left_W"]) > 0.0 and float(r["residual_force_rms_N"]) >= 0
        assert r["elevator_rms_deg"] == ""  # wrench mode: no tail servos
