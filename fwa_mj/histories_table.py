"""A run's time histories as one table: a column per signal and component, a row per control
period, written as Parquet (docs/guides/data.md).

:func:`history_columns` flattens a :class:`~fwa_mj.sim.RunResult` into named 1-D columns with
units; :func:`write_histories` writes them atomically (:func:`fwa_mj.outputs.atomic_write_bytes`)
as ``<stem>.histories.parquet``, which ``pandas.read_parquet`` and ``polars.read_parquet`` open.

Why Parquet: it is columnar (a plot of one signal reads one column), typed (float64, int64
and bool stay what they were, NaN stays NaN), compressed, carries per-column metadata (each
column's unit) and is read natively by pandas, polars, DuckDB, Arrow and MATLAB; the Arrow
library that writes it, pyarrow, is already installed with rerun-sdk. CSV loses types and
units; HDF5 needs another dependency.

Column names (one per component, time first):

    t_s                                  t_k = k ts, s
    p_W.x ... , v_W, omega_B, ...        the plant's true state (named axes x y z, roll pitch
                                         yaw, w x y z for quaternions)
    p_ref.x, v_ref, a_ref, euler_ref     the reference and the controller's attitude reference
    meas_p.x, meas_euler, meas_omega,    what the controller read (the estimator's output)
    meas_v_W
    F_cmd.x, M_cmd, F_applied, M_applied the command and what the actuators delivered
    U_W, disturbance_true, o1, o2        virtual control, total and external disturbances
    telemetry.<name>[i,j]                every telemetry channel of the controller, the
                                         declared ones and a custom controller's own
    actuators.<actuator>.<what>          the MuJoCo plant's actuators (command, achieved,
                                         rate_limited), then actuators.residual.Fx ...
    extra.<key>[.<subkey>][i]            every other per-period history the plant or the
                                         estimator keeps (body poses, wing angles, wind, ...)

Histories at another rate than the control period (the IMU's raw samples) are left out; the
recording has them.
"""

from __future__ import annotations

import io
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.outputs import atomic_write_bytes

if TYPE_CHECKING:
    from fwa_mj.sim import RunResult

__all__ = ["history_columns", "write_histories", "HISTORIES_SUFFIX", "TABLE_VERSION"]

HISTORIES_SUFFIX = "histories.parquet"
#: bumped when a column changes name or meaning
TABLE_VERSION = 1

_XYZ = ("x", "y", "z")
_RPY = ("roll", "pitch", "yaw")
_WXYZ = ("w", "x", "y", "z")
_WRENCH = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")

#: (RunResult field, axis names, unit) of the core histories, in column order
_CORE: tuple[tuple[str, Sequence[str], str], ...] = (
    ("p_W", _XYZ, "m"), ("v_W", _XYZ, "m/s"), ("q_WB", _WXYZ, ""), ("euler", _RPY, "rad"),
    ("omega_B", _XYZ, "rad/s"),
    ("p_ref", _XYZ, "m"), ("v_ref", _XYZ, "m/s"), ("a_ref", _XYZ, "m/s^2"),
    ("euler_ref", _RPY, "rad"),
    ("meas_p", _XYZ, "m"), ("meas_euler", _RPY, "rad"), ("meas_omega", _XYZ, "rad/s"),
    ("F_cmd", _XYZ, "N"), ("M_cmd", _XYZ, "N m"), ("F_applied", _XYZ, "N"),
    ("M_applied", _XYZ, "N m"), ("U_W", _XYZ, "m/s^2"),
    ("disturbance_true", _XYZ, "m/s^2"), ("o1", _XYZ, "m/s^2"), ("o2", _XYZ, "rad/s^2"),
)
#: units of the plant's own histories that have one unit throughout
_EXTRA_UNITS = {"meas_v_W": "m/s", "wind_W": "m/s", "wing_angles": "rad",
                "air_velocity_B": "m/s"}


def _index_names(shape: tuple[int, ...]) -> Iterator[tuple[tuple[int, ...], str]]:
    """(index, '[i,j]') of every element of an array of `shape` ('' for a scalar)."""
    for idx in np.ndindex(*shape):
        yield idx, ("[" + ",".join(str(i) for i in idx) + "]") if idx else ""


def _flatten(name: str, a: NDArray[Any], unit: str, out: dict[str, tuple[NDArray[Any], str]],
             axes: Sequence[str] | None = None) -> None:
    """Columns of an (n, ...) array: `name.<axis>` for a named last axis, else `name[i,j]`."""
    if axes is not None and a.ndim == 2 and a.shape[1] == len(axes):
        for i, ax in enumerate(axes):
            out[f"{name}.{ax}"] = (np.ascontiguousarray(a[:, i]), unit)
        return
    # C order: element j of a row is np.ndindex's j-th index (the width given: n may be 0)
    rows = a.reshape(a.shape[0], int(np.prod(a.shape[1:], dtype=np.int64)))
    for j, (_, suffix) in enumerate(_index_names(a.shape[1:])):
        out[name + suffix] = (np.ascontiguousarray(rows[:, j]), unit)


def _telemetry_units(res: RunResult) -> dict[str, str]:
    from fwa_mj.registry import controller_component

    try:
        return {c.name: c.unit for c in controller_component(res.scenario).telemetry}
    except (KeyError, ValueError):  # a controller no longer registered: no units to give
        return {}


def _actuator_columns(act: Mapping[str, Any], n: int,
                      out: dict[str, tuple[NDArray[Any], str]]) -> None:
    names, units = list(act["names"]), list(act["units"])
    for what in ("command", "achieved", "rate_limited"):
        a = np.asarray(act[what])
        for i, name in enumerate(names):
            out[f"actuators.{name}.{what}"] = (np.ascontiguousarray(a[:n, i]),
                                               "" if what == "rate_limited" else units[i])
    torque = np.asarray(act["torque_limited"])
    for i, side in enumerate(("left", "right")):
        out[f"actuators.torque_limited.{side}"] = (np.ascontiguousarray(torque[:n, i]), "")
    resid = np.asarray(act["residual"])
    for i, ax in enumerate(_WRENCH):
        out[f"actuators.residual.{ax}"] = (np.ascontiguousarray(resid[:n, i]),
                                           "N" if i < 3 else "N m")
    power = np.asarray(act["wing_power_W"])
    for i, side in enumerate(("left", "right")):
        out[f"actuators.wing_power.{side}"] = (np.ascontiguousarray(power[:n, i]), "W")


def _extra_columns(prefix: str, value: Any, n: int, unit: str,
                   out: dict[str, tuple[NDArray[Any], str]]) -> None:
    """Every (n, ...) numeric array in `value` (nested mappings by key); anything else (other
    lengths, text, the traceback) is left out."""
    if isinstance(value, Mapping):
        for key, v in value.items():
            _extra_columns(f"{prefix}.{key}", v, n, unit, out)
        return
    if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n \
            and value.dtype.kind in "biuf":
        axes = _XYZ if value.ndim == 2 and value.shape[1] == 3 else None
        _flatten(prefix, value, unit, out, axes)


def history_columns(res: RunResult) -> dict[str, tuple[NDArray[Any], str]]:
    """{column name: ((n,) values, unit)} of a run, in column order (module docstring)."""
    n = res.n
    out: dict[str, tuple[NDArray[Any], str]] = {"t_s": (np.asarray(res.t, float), "s")}
    for field, axes, unit in _CORE:
        _flatten(field, np.asarray(getattr(res, field)), unit, out, axes)
    units = _telemetry_units(res)
    for name, a in res.telemetry.items():
        _flatten(f"telemetry.{name}", np.asarray(a), units.get(name, ""), out)
    for key, value in res.extra.items():
        if key == "actuators" and isinstance(value, Mapping):
            _actuator_columns(value, n, out)
        elif key == "meas_v_W":
            _flatten("meas_v_W", np.asarray(value), "m/s", out, _XYZ)
        else:
            _extra_columns(f"extra.{key}", value, n, _EXTRA_UNITS.get(key, ""), out)
    return out


def histories_bytes(res: RunResult) -> bytes:
    """The Parquet file of :func:`history_columns`, each column's unit in its field metadata
    (``unit``), the run's identity in the file's (``fwa_mj.*``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    sc = res.scenario
    cols = history_columns(res)
    fields = [pa.field(name, pa.from_numpy_dtype(a.dtype),
                       metadata={"unit": unit} if unit else None)
              for name, (a, unit) in cols.items()]
    meta = {"fwa_mj.table_version": str(TABLE_VERSION), "fwa_mj.scenario": sc.name,
            "fwa_mj.plant": sc.plant.kind, "fwa_mj.controller": sc.controller.kind,
            "fwa_mj.seed": str(sc.seed), "fwa_mj.status": res.status.value,
            "fwa_mj.control_period_s": repr(sc.control_period_s)}
    table = pa.table([pa.array(a) for a, _ in cols.values()],
                     schema=pa.schema(fields, metadata=meta))
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return buf.getvalue()


def write_histories(res: RunResult, path: str | Path) -> Path:
    """Write the run's histories to `path` (``<stem>.histories.parquet``) atomically."""
    path = Path(path)
    atomic_write_bytes(path, histories_bytes(res))
    return path
