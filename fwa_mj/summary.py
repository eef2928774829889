"""The run summary a person reads: a metrics dict as a short table of labelled rows
(printed by `fwa-mj run` and `fwa-mj sweep --sample`, drawn into `fwa-mj report`'s figure).

Its numbers are formatted by :mod:`fwa_mj.columns`, as wherever else they appear.
"""

from __future__ import annotations

from typing import Any

from fwa_mj.columns import METRICS, TERMINAL_WIDTH, format_value, wrap_rows

__all__ = ["summary_table"]


def summary_table(m: dict[str, Any], end_to_end_s: float | None = None) -> str:
    """A short human summary of a metrics dict (its numbers as :mod:`fwa_mj.columns` writes
    them wherever they appear). end_to_end_s: the command's wall time so far (start-up,
    flight, metrics and files), given on the speed row."""
    def col(name: str, unit: bool = True) -> str:
        return METRICS[name].text(m, unit=unit)

    rows = [
        ("status", m["status"] + (f" ({m['reason']})" if m.get("reason") else "")),
        ("simulated", f"{col('t_end_s')} of {format_value(m['duration_s'], ' s')}"),
    ]
    rows.append((f"position RMSE (t >= {m['evaluation_start_s']:g} s)",
                 f"{col('position_rmse_norm_m')}  [x {col('position_rmse_x_m', False)}, "
                 f"y {col('position_rmse_y_m', False)}, z {col('position_rmse_z_m', False)}]"))
    rows.append(("position max error", col("position_max_error_m")))
    rows.append(("attitude RMSE (deg)", f"roll {col('attitude_rmse_roll_rad', False)}, pitch "
                                        f"{col('attitude_rmse_pitch_rad', False)}, yaw "
                                        f"{col('attitude_rmse_yaw_rad', False)}"))
    if m.get("step"):
        st = m["step"]
        rows.append(("step (" + st["axis"] + ")",
                     f"overshoot {format_value(st['overshoot_pct'], ' %')}, rise "
                     f"{format_value(st['rise_time_s'], ' s')}, settling "
                     f"{format_value(st['settling_time_s'], ' s')}"))
    rows.append(("control", f"force RMS {col('force_rms_N')}, torque RMS "
                            f"{col('torque_rms_Nm')}, saturated "
                            f"{col('saturation_fraction')} of periods"))
    if m.get("eso"):
        e = m["eso"]["z3_rmse_mps2"]
        rows.append(("LESO z3 error RMS (m/s^2)", f"x {format_value(e['x'])}, y "
                                                  f"{format_value(e['y'])}, z "
                                                  f"{format_value(e['z'])}"))
    if m.get("mpc"):
        rows.append(("MPC", f"{m['mpc']['solves']} solves, median "
                            f"{col('mpc_median_solve_us')}, p99 {col('mpc_p99_solve_us')}, "
                            f"fallbacks {col('mpc_fallbacks')}"))
    if m.get("actuation"):
        rows += _actuation_rows(m, col)
    if m.get("reference_feasibility"):
        rf = m["reference_feasibility"]
        rows.append(("reference vs envelope", "within it" if rf["feasible"] else
                     "NOT flyable: " + "; ".join(rf["notes"])))
    if m.get("expectation"):
        ex = m["expectation"]
        rows.append(("expectation", "met" if ex["met"] else "NOT met: " + "; ".join(ex["misses"])))
    speed = (f"{format_value(m['wall_s'], ' s', 3)} wall, "
             f"{format_value(m['realtime_factor'], 'x', 3)} real time")
    if end_to_end_s is not None:  # README "Speed": what each figure includes
        speed += f"; {end_to_end_s:.2f} s end to end"
    rows.append(("speed", speed))
    head = f"{m['scenario']}  plant={m['plant']}  controller={m['controller']}  seed={m['seed']}"
    if len(head) > TERMINAL_WIDTH:
        head = f"{m['scenario']}\n  plant={m['plant']}  controller={m['controller']}  " \
               f"seed={m['seed']}"
    return "\n".join([head, *wrap_rows(rows)])


def _actuation_rows(m: dict[str, Any], col: Any) -> list[tuple[str, str]]:
    """The run summary's lines on the actuators (the MuJoCo plant's ``actuation`` metrics,
    docs/design.md §12): the worst actuator at a bound, at its rate limit and (flapping
    mode) the flap hinge longest at the drive's torque limit, the residual wrench, the wings'
    power, the tail and the bank."""
    a = m["actuation"]

    def worst(what: str) -> str:
        name = a[f"{what}_max_actuator"]
        return "-" if name is None else f"{col(f'actuator_{what}_max_fraction')} ({name})"

    limits = f"worst at bound {worst('saturation')}, worst rate-limited {worst('rate_limit')}"
    if a.get("torque_limit_max_actuator") is not None:
        limits += f", worst torque-limited {worst('torque_limit')}"
    rows = [(f"actuators ({a['mode']})", limits),
            ("residual wrench RMS", f"force {col('residual_force_rms_N')}, moment "
                                    f"{col('residual_moment_rms_Nm')}"),
            ("wing power (mean)", f"left {col('wing_power_left_W')}, right "
                                  f"{col('wing_power_right_W')}")]
    if a["tail_deflection_rms_deg"]["elevator"] is not None:
        rows.append(("tail deflection RMS", f"elevator {col('elevator_rms_deg')}, rudder "
                                            f"{col('rudder_rms_deg')}"))
    bank = f"mean {col('bank_mean_deg')}, RMS {format_value(a['bank_rms_deg'], ' deg', 3)}"
    if a["coordinated_bank_deg"] is not None:
        bank += f" (coordinated turn {col('coordinated_bank_deg')})"
    rows.append(("bank", bank))
    if a.get("air", {}).get("airspeed_mean_mps") is not None:  # how it flew (flight metrics)
        rows.append(("flight", f"airspeed {col('airspeed_mean_mps')}, angle of attack "
                               f"{col('angle_of_attack_mean_deg')}, along track "
                               f"{col('along_track_error_mean_m')}, cross-track RMSE "
                               f"{col('cross_track_rmse_m')}, "
                               f"{col('energy_per_metre_J_per_m')} of wing work"))
    return rows
