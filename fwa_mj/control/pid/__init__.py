"""The cascaded PID baseline as a component (``controller.kind: pid``; docs/design.md §7)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from fwa_mj.control.pid.config import PidConfig, PidSettings
from fwa_mj.registry import ControllerComponent, register_controller

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import ControllerContext
    from fwa_mj.control.pid.controller import CascadedPid

__all__ = ["PidConfig", "PidSettings", "build"]


def build(sc: Scenario, ctx: ControllerContext) -> CascadedPid:
    from fwa_mj.control.pid.controller import CascadedPid

    return CascadedPid(sc.controller.pid, sc.controller.attitude_reference, ctx)


register_controller(ControllerComponent(
    name="pid", doc="a fairly tuned cascaded PID (same bandwidth class as the LADRC loop)",
    settings=PidSettings, build=build))
