"""The ornithopter autopilot as a component (``controller.kind: ornithopter_tecs``;
docs/autopilot.md): total-energy control on the flap frequency and the pitch, lateral path
following to a bank, bank by differential amplitude and rudder, the aircraft's aerodynamic
database fed forward. It commands the flapping actuation's settings directly."""

from __future__ import annotations

from fwa_mj.control.ornithopter.config import TecsConfig, TecsSettings

__all__ = ["TecsConfig", "TecsSettings"]
