"""The metric columns every table shows, and the one way a metric value is written for people.

A :class:`Column` names one number of a run's metrics dict (:func:`fwa_mj.metrics.
compute_metrics`): its column name in files, its path into the dict, the unit it is shown in,
a short label and how many significant digits people see. The sweep CSV and summary
(:mod:`fwa_mj.sweep`), `fwa-mj compare` (:mod:`fwa_mj.compare`) and the run summary
(:func:`fwa_mj.summary.summary_table`) take their columns from :data:`METRICS`, so the same quantity
has the same name, unit and number format wherever it appears. Files keep the exact values
in SI units (each table picks its columns and their order); only the human text is rounded
and, where people read degrees (the recording's plots do), converted: attitude errors are
stored in rad and shown in deg.

:func:`wrap_rows` lays out a two-column text table (label, value) within a terminal width,
continuing a long value on lines of its own under the value column.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Column", "METRICS", "format_value", "wrap_rows", "TERMINAL_WIDTH"]

#: the width every table printed by the CLI fits in (characters)
TERMINAL_WIDTH = 100


def format_value(x: Any, unit: str = "", digits: int = 4) -> str:
    """A value for people: ``-`` when there is none (null), a float to `digits` significant
    digits (``g`` format), anything else as ``str``; `unit` is appended as written (``" m"``,
    or ``"x"`` with no space), never after ``-``."""
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}{unit}"
    return f"{x}{unit}"


@dataclass(frozen=True)
class Column:
    """One number of the metrics dict as tables show it.

    name: the column's name in CSV and JSON files. path: the keys leading to it in the metrics
    dict. unit: the unit it is shown in (after `scale`; "" for a count). label: a short
    human name. digits: significant digits shown to people. scale: shown = value * scale (a
    fraction shown in %); files keep the value itself.
    """

    name: str
    path: tuple[str, ...]
    unit: str
    label: str
    digits: int = 4
    scale: float = 1.0

    @property
    def header(self) -> str:
        """The label with the unit, e.g. ``RMSE x (m)``."""
        return f"{self.label} ({self.unit})" if self.unit else self.label

    def get(self, metrics: Mapping[str, Any] | None) -> Any:
        """The value in `metrics` as stored there; None where the path leads nowhere (no
        metrics, or a section that is null, e.g. ``mpc`` of a PID run)."""
        node: Any = metrics
        for k in self.path:
            if not isinstance(node, Mapping):
                return None
            node = node.get(k)
        return node

    def format(self, value: Any, *, unit: bool = True, digits: int | None = None) -> str:
        """`value` (as stored) for people: scaled, rounded to the column's digits (or
        `digits`), with the unit unless `unit` is false."""
        if value is not None and self.scale != 1.0:
            value = value * self.scale
        return format_value(value, f" {self.unit}" if unit and self.unit else "",
                            self.digits if digits is None else digits)

    def text(self, metrics: Mapping[str, Any] | None, *, unit: bool = True) -> str:
        """The column's value in `metrics`, formatted."""
        return self.format(self.get(metrics), unit=unit)

    def renamed(self, name: str) -> Column:
        """The same column under another file name."""
        return dataclasses.replace(self, name=name)


_DEG_PER_RAD = 180.0 / math.pi

#: Every metric column, by name. Solve times are wall-clock figures: 3 digits.
METRICS: Mapping[str, Column] = {c.name: c for c in (
    Column("t_end_s", ("t_end_s",), "s", "simulated"),
    Column("position_rmse_x_m", ("position_rmse_m", "x"), "m", "RMSE x"),
    Column("position_rmse_y_m", ("position_rmse_m", "y"), "m", "RMSE y"),
    Column("position_rmse_z_m", ("position_rmse_m", "z"), "m", "RMSE z"),
    Column("position_rmse_norm_m", ("position_rmse_m", "norm"), "m", "RMSE norm"),
    Column("position_max_error_m", ("position_max_error_m", "norm"), "m", "max error"),
    # stored in rad (metrics.json, CSV), shown in deg as the recording's attitude plots are
    Column("attitude_rmse_roll_rad", ("attitude_rmse_rad", "roll"), "deg", "roll RMSE",
           scale=_DEG_PER_RAD),
    Column("attitude_rmse_pitch_rad", ("attitude_rmse_rad", "pitch"), "deg", "pitch RMSE",
           scale=_DEG_PER_RAD),
    Column("attitude_rmse_yaw_rad", ("attitude_rmse_rad", "yaw"), "deg", "yaw RMSE",
           scale=_DEG_PER_RAD),
    Column("force_rms_N", ("control", "force_rms_N"), "N", "force RMS"),
    Column("torque_rms_Nm", ("control", "torque_rms_Nm"), "N m", "torque RMS"),
    Column("saturation_fraction", ("control", "saturation_fraction"), "%", "saturated",
           scale=100.0),
    Column("mpc_median_solve_us", ("mpc", "median_solve_us"), "us", "MPC median", digits=3),
    Column("mpc_p99_solve_us", ("mpc", "p99_solve_us"), "us", "MPC p99", digits=3),
    Column("mpc_fallbacks", ("mpc", "fallbacks"), "", "MPC fallbacks"),
    # the MuJoCo plant's actuators, in either actuation mode (null on the reduced plant)
    Column("actuator_saturation_max_fraction", ("actuation", "saturation_max_fraction"), "%",
           "worst at bound", digits=3, scale=100.0),
    Column("actuator_rate_limit_max_fraction", ("actuation", "rate_limit_max_fraction"), "%",
           "worst rate-limited", digits=3, scale=100.0),
    Column("actuator_torque_limit_max_fraction", ("actuation", "torque_limit_max_fraction"),
           "%", "worst torque-limited", digits=3, scale=100.0),
    Column("residual_force_rms_N", ("actuation", "residual_force_rms_N"), "N",
           "residual F RMS", digits=3),
    Column("residual_moment_rms_Nm", ("actuation", "residual_moment_rms_Nm"), "N m",
           "residual M RMS", digits=3),
    Column("wing_power_left_W", ("actuation", "mean_power_W", "wing_left"), "W",
           "power L wing", digits=3),
    Column("wing_power_right_W", ("actuation", "mean_power_W", "wing_right"), "W",
           "power R wing", digits=3),
    Column("elevator_rms_deg", ("actuation", "tail_deflection_rms_deg", "elevator"), "deg",
           "elevator RMS", digits=3),
    Column("rudder_rms_deg", ("actuation", "tail_deflection_rms_deg", "rudder"), "deg",
           "rudder RMS", digits=3),
    Column("bank_mean_deg", ("actuation", "bank_mean_deg"), "deg", "mean bank", digits=3),
    Column("coordinated_bank_deg", ("actuation", "coordinated_bank_deg"), "deg",
           "coordinated bank", digits=3),
)}


def wrap_rows(rows: Sequence[tuple[str, str]], *, indent: int = 2,
              width: int = TERMINAL_WIDTH) -> list[str]:
    """Lines of a (label, value) table, every one at most `width` characters: labels padded
    to the longest, a value too long for the rest of the line broken at spaces (or commas)
    and continued under the value column. A label too long to leave 30 characters for its
    value puts the value on the lines below."""
    pad = " " * indent
    label_w = max((len(k) for k, _ in rows), default=0)
    lines: list[str] = []
    for key, value in rows:
        if indent + label_w + 2 + 30 <= width:
            head, hang = f"{pad}{key:<{label_w}}  ", " " * (indent + label_w + 2)
        else:  # pragma: no cover - no label of ours is this long
            lines.append(f"{pad}{key}")
            head = hang = pad + "  "
        lines.extend(textwrap.wrap(value, width=width, initial_indent=head,
                                   subsequent_indent=hang, break_on_hyphens=False)
                     or [head.rstrip()])
    return lines
