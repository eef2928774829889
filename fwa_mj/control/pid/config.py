"""Settings of the cascaded PID baseline: the ``controller.pid`` section."""

from __future__ import annotations

from dataclasses import dataclass

from fwa_mj.schema import flag, num, section


@dataclass(frozen=True)
class PidConfig:
    """Cascaded PID baseline (docs/design.md §7). Null gains are derived from the bandwidths
    below."""

    position_bandwidth_radps: float = num(
        15.0, "closed-loop bandwidth of the position loop (same class as LADRC's wc)", "rad/s",
        lo=0, lo_open=True)
    attitude_bandwidth_radps: float = num(40.0, "closed-loop bandwidth of the attitude loop",
                                          "rad/s", lo=0, lo_open=True)
    damping: float = num(1.0, "damping ratio of each loop", lo=0, lo_open=True)
    integral_ratio: float = num(0.2, "integral corner as a fraction of the bandwidth", lo=0)
    derivative_filter_s: float = num(0.0, "first-order filter on the measured-rate derivative "
                                     "(0: none)", "s", lo=0)
    velocity_feedforward: bool = flag(False, "add Kd * v_ref (the reference's analytic "
                                      "velocity) to the derivative-on-measurement term; "
                                      "LADRC-MPC gets no such signal")


@dataclass(frozen=True)
class PidSettings:
    """The keys the PID owns under ``controller:``."""

    pid: PidConfig = section(PidConfig, "PID baseline")
