"""Sweep sampling designs (issue #13 item 8): `sampling: latin_hypercube | sobol`.

Latin-hypercube strata hold one sample each per parameter; a power-of-two Sobol' design is
balanced (one point per dyadic interval of each parameter, one per cell of a 2-D grid of the
first two); designs are pure functions of (seed, grid cell), so a worker, a fresh process and
`--sample K` all get the same row."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

from fwa_mj.cli import main
from fwa_mj.sweep import load_sweep, run_sweep, sample_values
from fwa_mj.sweep.study import Study

SCEN = Path(__file__).resolve().parent.parent / "scenarios"

SWEEP = """\
name: design
scenario: {base}
duration_s: 0.2
overrides: {{evaluation_start_s: 0.0}}
samples: {samples}
seed: {seed}
sampling: {sampling}
parameters:
  - {{kind: uniform, key: plant.mass_scale, low: 0.8, high: 1.25}}
  - {{kind: normal, key: noise.position_sigma_m, mean: 0.002, std: 0.001}}
  - {{kind: uniform, key: "plant.inertia_scale[2]", low: 0.7, high: 1.4}}
{extra}"""


def _study(tmp_path: Path, sampling: str, samples: int, seed: int = 5, extra: str = "",
           name: str = "design.yaml") -> Study:
    f = tmp_path / name
    f.write_text(SWEEP.format(base=SCEN / "paper_spiral_disturbed.yaml", samples=samples,
                              seed=seed, sampling=sampling, extra=extra))
    return load_sweep(f)


def _unit(study: Study, rows: range | None = None) -> np.ndarray:
    """(n, 3) the samples' positions in [0, 1) per parameter (the normal one through its
    CDF), rows in sample order."""
    rows = rows if rows is not None else range(study.total)
    vals = [sample_values(study, i)[1] for i in rows]
    u = np.array([[v["plant.mass_scale"], v["noise.position_sigma_m"],
                   v["plant.inertia_scale[2]"]] for v in vals])
    u[:, 0] = (u[:, 0] - 0.8) / 0.45
    u[:, 1] = norm.cdf((u[:, 1] - 0.002) / 0.001)
    u[:, 2] = (u[:, 2] - 0.7) / 0.7
    return u


@pytest.mark.parametrize("n", [7, 16, 50])
def test_latin_hypercube_strata_hold_one_sample_each(tmp_path: Path, n: int) -> None:
    u = _unit(_study(tmp_path, "latin_hypercube", n))
    for j in range(3):
        strata = np.floor(u[:, j] * n + 1e-9).astype(int)
        assert sorted(strata) == list(range(n)), f"parameter {j}"


def test_random_sampling_does_not_stratify(tmp_path: Path) -> None:
    """The check above can fail: 50 independent draws leave strata empty."""
    u = _unit(_study(tmp_path, "random", 50))
    assert len(set(np.floor(u[:, 0] * 50).astype(int))) < 50


def test_sobol_power_of_two_is_balanced(tmp_path: Path) -> None:
    n = 32
    u = _unit(_study(tmp_path, "sobol", n))
    for j in range(3):
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))
    # the first two dimensions of Sobol' form a (0, m, 2)-net: one point per 8 x 4 cell
    cells = np.floor(u[:, 0] * 8).astype(int) * 4 + np.floor(u[:, 1] * 4).astype(int)
    assert sorted(cells) == list(range(n))
    assert np.all((u > 0) & (u < 1))


def test_sobol_needs_a_power_of_two(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(SWEEP.format(base=SCEN / "paper_spiral_disturbed.yaml", samples=200, seed=1,
                              sampling="sobol", extra=""))
    assert main(["sweep", str(f), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "samples: expected a power of two" in err and "128 or 256" in err


@pytest.mark.parametrize("sampling", ["latin_hypercube", "sobol"])
def test_designs_are_seeded_and_reproducible(tmp_path: Path, sampling: str) -> None:
    a = _unit(_study(tmp_path, sampling, 16, seed=5))
    b = _unit(_study(tmp_path, sampling, 16, seed=5, name="again.yaml"))
    c = _unit(_study(tmp_path, sampling, 16, seed=6, name="other.yaml"))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # any order of asking gives the same rows (workers take samples in any order)
    study = _study(tmp_path, sampling, 16, seed=5, name="order.yaml")
    np.testing.assert_array_equal(_unit(study, range(15, -1, -1))[::-1], a)


def test_each_grid_cell_is_its_own_design(tmp_path: Path) -> None:
    extra = "  - {kind: grid, key: controller.ladrc.w0_radps, values: [30, 45]}\n"
    study = _study(tmp_path, "latin_hypercube", 8, extra=extra)
    assert study.total == 16
    u = _unit(study)
    for cell in (u[:8], u[8:]):
        for j in range(3):
            assert sorted(np.floor(cell[:, j] * 8 + 1e-9).astype(int)) == list(range(8))
    assert not np.allclose(u[:8], u[8:])
    w0 = [sample_values(study, i)[1]["controller.ladrc.w0_radps"] for i in range(16)]
    assert w0 == [30] * 8 + [45] * 8


def test_sampling_changes_the_definition_hash_but_random_keeps_it(tmp_path: Path) -> None:
    rnd = _study(tmp_path, "random", 4)
    lhs = _study(tmp_path, "latin_hypercube", 4, name="lhs.yaml")
    text = (tmp_path / "design.yaml").read_text().replace("sampling: random\n", "")
    (tmp_path / "plain.yaml").write_text(text)
    plain = load_sweep(tmp_path / "plain.yaml")
    assert plain.definition_sha256 == rnd.definition_sha256 != lhs.definition_sha256


def test_sample_k_reflies_the_values_of_the_sweep(tmp_path: Path) -> None:
    """The CSV written by two worker processes, a fresh process's sample_values and
    `fwa-mj sweep --sample K` (its manifest's scenario) agree on sample K's values."""
    study = _study(tmp_path, "latin_hypercube", 4)
    out = tmp_path / "o"
    out.mkdir()
    run_sweep(study, out, workers=2)
    with (out / "design.csv").open() as fh:
        rows = {int(r["sample"]): r for r in csv.DictReader(fh)}
    k = 2
    code = ("import json, sys; from fwa_mj.sweep import load_sweep, sample_values; "
            "print(json.dumps(sample_values(load_sweep(sys.argv[1]), int(sys.argv[2]))[1]))")
    fresh = json.loads(subprocess.run([sys.executable, "-c", code, str(study.path), str(k)],
                                      capture_output=True, text=True, check=True).stdout)
    single = tmp_path / "single"
    single.mkdir()
    assert main(["sweep", str(study.path), "--sample", str(k), "--out", str(single),
                 "--no-record", "--quiet"]) == 0
    (manifest,) = single.glob("*.manifest.json")
    flown = json.loads(manifest.read_text())["scenario_resolved"]
    for name, value in fresh.items():
        assert float(rows[k][name]) == pytest.approx(value, rel=1e-12), name
    assert flown["plant"]["mass_scale"] == pytest.approx(fresh["plant.mass_scale"], rel=1e-15)
    assert flown["noise"]["position_sigma_m"][0] == pytest.approx(
        fresh["noise.position_sigma_m"], rel=1e-15)
    assert flown["plant"]["inertia_scale"][2] == pytest.approx(
        fresh["plant.inertia_scale[2]"], rel=1e-15)
