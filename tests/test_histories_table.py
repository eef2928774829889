"""Time histories as data (fwa_mj/histories_table.py): `fwa-mj run` writes a Parquet file
beside its metrics that pandas opens, with a custom controller's telemetry in it and in the
recording; `fwa-mj export` writes the same file again from the manifest."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from test_record import Readback

from fwa_mj import cli
from fwa_mj.histories_table import history_columns
from fwa_mj.scenario import load_scenario
from fwa_mj.sim import simulate

STEM = "tel-reduced-custom"

CONTROLLER = textwrap.dedent('''
    import numpy as np
    from fwa_mj.control.base import Command

    class Hover:
        """Holds the weight; reports its own signals (a custom controller's telemetry)."""

        def __init__(self, params, ctx):
            self.ctx = ctx
            self.k = 0

        def reset(self, measurement):
            self.k = 0

        def update(self, t, measurement, reference):
            self.k += 1
            F = np.array([0.0, 0.0, self.ctx.mass_kg * self.ctx.gravity_mps2])
            return Command(F_B=F, M_B=np.zeros(3),
                           telemetry={"twice_t": 2.0 * t, "count": self.k,
                                      "pair": np.array([t, -t])})
''')


def _scenario_file(tmp_path: Path) -> Path:
    (tmp_path / "hover_ctl.py").write_text(CONTROLLER)
    path = tmp_path / "tel.yaml"
    path.write_text(textwrap.dedent("""
        name: tel
        duration_s: 1.0
        evaluation_start_s: 0.5
        reference: {kind: step, start_m: [0, 0, 0], target_m: [0, 0, 0]}
        controller: {kind: custom, entry: "hover_ctl.py:Hover"}
    """))
    return path


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("hist")
    scenario = _scenario_file(tmp)
    out = tmp / "out"
    out.mkdir()
    assert cli.main(["run", str(scenario), "--out", str(out), "--allow-code", "--quiet"]) == 0
    return out


def test_run_writes_a_parquet_file_pandas_reads_with_the_custom_telemetry(flown: Path) -> None:
    path = flown / f"{STEM}.histories.parquet"
    df = pd.read_parquet(path)
    assert len(df) == 100  # one row per 10 ms period over 1 s
    t = df["t_s"].to_numpy()
    np.testing.assert_array_equal(t, np.arange(100) * 0.01)
    # the controller's own values, read back: 2 t, its period count, and a vector channel
    np.testing.assert_array_equal(df["telemetry.twice_t"].to_numpy(), 2.0 * t)
    np.testing.assert_array_equal(df["telemetry.count"].to_numpy(), np.arange(1, 101))
    np.testing.assert_array_equal(df["telemetry.pair[1]"].to_numpy(), -t)
    # the command it gave and the state it flew are there too, in SI units
    np.testing.assert_allclose(df["F_cmd.z"].to_numpy(), 0.6 * 9.8)
    schema = pq.read_schema(path)
    assert schema.field("p_W.z").metadata == {b"unit": b"m"}
    assert schema.metadata[b"fwa_mj.scenario"] == b"tel"


def test_the_manifest_records_the_histories_file(flown: Path) -> None:
    manifest = json.loads((flown / f"{STEM}.manifest.json").read_text())
    assert manifest["outputs"]["histories"] == f"{STEM}.histories.parquet"


def test_the_custom_telemetry_is_in_the_recording(flown: Path) -> None:
    rb = Readback(flown / f"{STEM}.rrd")
    assert "/plots/telemetry/twice_t" in rb.entities
    assert "/plots/telemetry/pair" in rb.entities
    t, vals = rb.column("/plots/telemetry/twice_t:Scalars:scalars")
    assert vals[50] == [2.0 * t[50] * 1e-9]


def test_columns_equal_the_run_result(tmp_path: Path) -> None:
    """Every core history lands in its named column unchanged (a reference: the RunResult)."""
    res = simulate(load_scenario("scenarios/paper_spiral_disturbed.yaml",
                                 {"duration_s": 2.5}))
    cols = history_columns(res)
    np.testing.assert_array_equal(cols["p_W.y"][0], res.p_W[:, 1])
    np.testing.assert_array_equal(cols["euler_ref.yaw"][0], res.euler_ref[:, 2])
    np.testing.assert_array_equal(cols["telemetry.eso_z[2,1]"][0], res.telemetry["eso_z"][:, 2, 1])
    np.testing.assert_array_equal(cols["M_applied.x"][0], res.M_applied[:, 0])
    assert cols["M_applied.x"][1] == "N m"
    assert all(a.shape == (res.n,) for a, _ in cols.values())


def test_no_histories_flag_and_export_write_the_same_file(tmp_path: Path) -> None:
    scenario = _scenario_file(tmp_path)
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    assert cli.main(["run", str(scenario), "--out", str(a), "--allow-code", "--quiet"]) == 0
    assert cli.main(["run", str(scenario), "--out", str(b), "--allow-code", "--quiet",
                     "--no-histories"]) == 0
    assert not (b / f"{STEM}.histories.parquet").exists()
    manifest = json.loads((b / f"{STEM}.manifest.json").read_text())
    assert manifest["outputs"]["histories"] is None
    # export names code: refused without --allow-code, as run --from-manifest is
    assert cli.main(["export", str(b), "--quiet"]) == 2
    assert cli.main(["export", str(b), "--allow-code", "--quiet"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(a / f"{STEM}.histories.parquet"),
                                  pd.read_parquet(b / f"{STEM}.histories.parquet"))
    # an existing file is kept unless --force
    assert cli.main(["export", str(b), "--allow-code", "--quiet"]) == 2
    assert cli.main(["export", str(b), "--allow-code", "--quiet", "--force"]) == 0
