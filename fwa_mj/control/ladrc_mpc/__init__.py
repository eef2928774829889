"""The article's controller as a component (``controller.kind: ladrc_mpc``): an LADRC position
loop (tracking differentiator, LESO, PD law with disturbance compensation; article §3.1) over a
condensed Δu MPC attitude loop on OSQP (article §3.2).

Telemetry per control period: ``eso_z`` (3, 3), the LESO states [z1, z2, z3] of channels x, y, z
(m, m/s, m/s^2); ``mpc_solve_s``, ``mpc_iterations``, ``mpc_fallback``: the attitude QP's wall
time, OSQP iterations and whether the plan fell back (docs/design.md §6).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from fwa_mj.control.ladrc_mpc.config import LadrcConfig, LadrcMpcSettings, MpcConfig
from fwa_mj.control.ladrc_mpc.metrics import ESO_DOC, MPC_DOC, metrics
from fwa_mj.registry import ControllerComponent, Telemetry, register_controller
from fwa_mj.schema import Issue

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import ControllerContext
    from fwa_mj.control.ladrc_mpc.controller import LadrcMpc

__all__ = ["LadrcConfig", "MpcConfig", "LadrcMpcSettings", "TELEMETRY", "build", "checks"]

TELEMETRY = (
    Telemetry("eso_z", (3, 3), unit="m, m/s, m/s^2",
              doc="LESO states [z1, z2, z3] per position channel x, y, z"),
    Telemetry("mpc_solve_s", unit="s", doc="wall time of the attitude QP solve"),
    Telemetry("mpc_iterations", dtype="int", doc="OSQP iterations of the solve"),
    Telemetry("mpc_fallback", dtype="bool", doc="the QP failed and the plan fell back"),
)


def build(sc: Scenario, ctx: ControllerContext) -> LadrcMpc:
    from fwa_mj.control.ladrc_mpc.controller import LadrcMpc

    c = sc.controller
    return LadrcMpc(c.ladrc, c.mpc, c.attitude_reference, ctx)


def checks(sc: Scenario, scenario_dir: Path | None) -> list[Issue]:
    """Each LADRC channel's nominal discrete closed loop (plant, LESO, PD law) is stable
    (docs/design.md §4: w0 ts < 2 is not enough)."""
    from fwa_mj.control.ladrc_mpc.ladrc import closed_loop_spectral_radius

    issues: list[Issue] = []
    if sc.controller.mpc.solver == "daqp":
        import importlib.util

        if importlib.util.find_spec("daqp") is None:
            issues.append(Issue("controller.mpc.solver", (
                "expected an installed daqp for solver daqp, got none: pip install "
                "'fwa-mj[fast]' (or daqp), or use solver osqp")))
    lc = sc.controller.ladrc
    wc = lc.wc_ratio * lc.w0_radps
    ts = sc.control_period_s
    rho = closed_loop_spectral_radius(lc.w0_radps, wc, lc.b0, ts, lc.discretization,
                                      td_h=lc.td_h_s)
    if not rho < 1.0:
        issues.append(Issue("controller.ladrc.w0_radps", (
            f"expected a nominal discrete closed loop with spectral radius < 1, got {rho:.3f} "
            f"at w0 = {lc.w0_radps:g} rad/s, wc = {wc:g} rad/s, ts = {ts:g} s "
            f"({lc.discretization} LESO): lower w0 or wc_ratio, or shorten "
            f"control_period_s")))
    return issues


register_controller(ControllerComponent(
    name="ladrc_mpc", doc="the article's LADRC position loop over an MPC attitude loop",
    settings=LadrcMpcSettings, build=build, telemetry=TELEMETRY, checks=checks,
    metrics=metrics, metrics_doc=ESO_DOC + MPC_DOC,
    input_gain=lambda sc: sc.controller.ladrc.b0))
