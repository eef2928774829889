"""Rerun recordings of a run: the one package that imports rerun (issue #4; docs/design.md §1, §11).

A passive sink, like ``mujoco.viewer.launch_passive`` where the caller owns the loop: the run is
over when :func:`write_recording` sees it, and the recording is built from the
:class:`~fwa_mj.sim.RunResult` histories alone. Every time series goes in one
``send_columns`` call per entity (docs/design.md §11: ~10 µs per frame against 270-720 µs for
``log`` per frame); the aircraft geometry, the reference path and the flown path are logged once as
static; the aircraft is posed at ``pose_rate_hz`` per simulated second.

Entity paths (timeline ``sim_time``, a duration from the start of the run):

    world                          ViewCoordinates RIGHT_HAND_Z_UP (static; docs/design.md §1: W is
                                   z up)
    world/reference_path           LineStrips3D, the whole reference over the scenario, dashed
                                   and thinner than the flown path (static)
    world/flown_path               LineStrips3D, the true position over the run (static)
    world/reference_point          Points3D, the reference now (pose rate)
    world/aircraft_now             Points3D, the aircraft's position now (pose rate)
    world/aircraft/<body>          Transform3D of each MJCF body in W (pose rate): the MuJoCo
                                   plant's own body poses when it keeps them (in flapping mode
                                   also the elevator and rudder, on their hinges), else the
                                   fuselage at (p_W, q_WB) and the wings on the stroke schedule
    world/aircraft/<body>/<kind>   its geoms: boxes, ellipsoids, capsules, cylinders, mesh<i>
                                   (static, in the body frame)
    world/chase_camera             Pinhole + Transform3D (pose rate): the close-up view's eye
    world/arrows/force             commanded force R_WB F_cmd at the aircraft (pose rate)
    world/arrows/disturbance       o1 at the aircraft (pose rate; only when o1 is ever non-zero)
    world/arrows/wind              wind velocity at the aircraft (pose rate; only with wind)
    plots/position/{x,y,z}         [actual, reference], m
    plots/position_error           [x, y, z, norm] of p_W - p_ref, m
    plots/attitude/{roll,pitch,yaw} [actual, reference], deg
    plots/force/{commanded,limit}  F_B commanded, and +/- its limit, N
    plots/moment/{commanded,limit} M_B commanded, and +/- its limit, N m
    plots/saturation               [force axes at the limit, moment axes at the limit]
    plots/eso/{x,y,z}              [LESO z3, true total disturbance], m/s^2 (when present)
    plots/mpc/{solve_time_us,iterations,fallbacks}   (when the controller has an MPC;
                                   fallbacks is the running count)
    plots/actuators/<actuator>     [commanded, achieved] of each actuator of the MuJoCo plant's
                                   actuation mode (angles in deg), .../range its bounds, and
                                   .../asked what an actuator-output controller asked (before
                                   the clipping to the bounds)
    plots/residual/{force,moment}  demanded minus achievable body wrench, N, N m
    plots/wing_power               [left, right] wing servo power, mean over a nominal beat, W
    plots/air/{airspeed,angle_of_attack,sideslip}  [instantaneous, mean over a nominal beat]
                                   of the true air data, m/s and deg (flapping mode)
    plots/telemetry/<name>         each telemetry channel of the controller that no other plot
                                   draws (a custom controller's own signals), a line per element
    scenario                       TextDocument: the resolved scenario as YAML (static)
    metrics                        TextDocument: a summary and metrics.json (static)

The file is written to ``<file>.partial`` and renamed into place once the writer is closed
(an ``.rrd`` whose writer was killed has no footer, docs/design.md §11), so the final name only ever
holds a recording that ``rerun rrd verify`` accepts. A Ctrl-C while writing closes the stream
and keeps what was written (the metrics document, logged first, marked truncated) before the
interrupt propagates.

By job: :mod:`~fwa_mj.record.geometry` the aircraft from the MJCF (no rerun import),
:mod:`~fwa_mj.record.blueprint` the default layout, :mod:`~fwa_mj.record.writer` the
recording itself, :mod:`~fwa_mj.record.viewer` opening it.
"""

from fwa_mj.record.blueprint import TIMELINE, build_blueprint
from fwa_mj.record.geometry import (
    AircraftModel,
    GeomSet,
    aircraft_poses,
    builtin_mjcf,
    load_aircraft_model,
)
from fwa_mj.record.viewer import rerun_command, view_recording
from fwa_mj.record.writer import (
    APPLICATION_ID,
    DEFAULT_POSE_RATE_HZ,
    recording_id,
    write_recording,
)

__all__ = ["APPLICATION_ID", "TIMELINE", "DEFAULT_POSE_RATE_HZ", "AircraftModel",
           "GeomSet", "load_aircraft_model", "builtin_mjcf", "aircraft_poses",
           "write_recording", "build_blueprint", "recording_id", "rerun_command",
           "view_recording"]
