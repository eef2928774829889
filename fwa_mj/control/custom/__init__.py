"""A user's own controller as a component (``controller.kind: custom``).

``controller.entry`` names the class, as ``package.module:Class`` (an importable module) or
``path/to/file.py:Class`` (a file, relative to the scenario's folder); ``controller.params`` is
passed to it as given. The class is built as ``Class(params, context)`` and must implement the
controller protocol (:class:`fwa_mj.control.base.Controller`). A scenario that names code makes
the rig import and run it: scenario files from others are like scripts.

``controller.output`` says what the class returns: ``wrench`` (a body wrench, the default) or
the name of an actuator set the plant takes (``flapping``: the MuJoCo plant's flap drive and
tail, ``plant.mujoco.actuation: flapping``). The loader checks it against the plant before
anything is imported (docs/design.md, "Components"). A class may declare it too, as a class
attribute ``output = "flapping"``; then the scenario must say the same, or the controller is
not built. Its context then holds those actuators and the aircraft's aerodynamic database, and
each ``Command`` it returns must carry ``actuators`` and no wrench (else the run ends as
invalid at the first command): a controller cannot be flown as the other kind by mistake.

A controller that is meant to stay can instead register a component of its own
(:func:`fwa_mj.registry.register_controller`, or the ``fwa_mj.controllers`` entry point of an
installed package) and be flown by name.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fwa_mj.control.ladrc_mpc.metrics import ESO_DOC, eso_metrics
from fwa_mj.registry import ControllerComponent, register_controller
from fwa_mj.schema import Issue, mapping, text

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.control.base import Controller, ControllerContext

__all__ = ["CustomSettings", "load_custom_controller", "build"]


@dataclass(frozen=True)
class CustomSettings:
    """The keys a custom controller owns under ``controller:``."""

    entry: str | None = text(None, "custom controller 'package.module:Class' or "
                             "'file.py:Class'", nullable=True)
    params: dict[str, object] = mapping("custom controller parameters, passed as given")
    output: str = text("wrench", "what the custom controller returns: wrench (Command.F_B, "
                       "M_B) or the name of an actuator set the plant takes (flapping: "
                       "Command.actuators = f Hz, A_L, A_R, elevator, rudder rad, on "
                       "plant.mujoco.actuation: flapping)")


def load_custom_controller(entry: str, params: dict[str, Any],
                           ctx: ControllerContext) -> Controller:
    """Import 'package.module:Class' (or 'file.py:Class') and build it as Class(params, ctx).

    Raises ValueError, naming the entry, for anything that stops it being built."""
    from fwa_mj.control.base import Controller

    if ":" not in entry:
        raise ValueError(f"controller.entry: expected 'package.module:Class', got {entry!r}")
    mod_name, _, attr = entry.rpartition(":")
    if mod_name.endswith(".py"):
        module = _import_file(Path(mod_name))
    else:
        try:
            module = _import_module(mod_name)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # noqa: B036 - ImportError, or the module's own error
            raise ValueError(f"controller.entry: cannot import module {mod_name!r}: "
                             f"{exc}") from exc
    cls = getattr(module, attr, None)
    if cls is None:
        raise ValueError(f"controller.entry: module {mod_name!r} has no {attr!r}")
    declared = getattr(cls, "output", None)
    if isinstance(declared, str) and declared != ctx.output:
        raise ValueError(f"controller.output: {entry} declares output = {declared!r}, but the "
                         f"scenario says {ctx.output!r}; set controller.output: {declared}")
    try:
        ctrl = cls(params, ctx)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: B036 - the user's constructor refused its params
        # (or called sys.exit): bad input, never the end of the rig
        raise ValueError(f"controller.entry: {entry} could not be built with params "
                         f"{params}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(ctrl, Controller):
        raise ValueError(f"controller.entry: {entry} does not implement the controller "
                         f"protocol (reset(measurement), update(t, measurement, reference))")
    return ctrl


def _import_module(name: str) -> Any:
    """Import a module by name as ``python -m`` would find it: the working directory first
    (so ``examples.simple_pd:SimplePd`` works from the checkout, as the README shows; the
    ``fwa-mj`` script alone would not see the working directory), then the installed ones."""
    cwd = str(Path.cwd())
    added = cwd not in sys.path
    if added:
        sys.path.insert(0, cwd)
    try:
        return importlib.import_module(name)
    finally:
        if added:
            sys.path.remove(cwd)


def _import_file(path: Path) -> Any:
    """Import a controller from a .py file (the scenario loader made the path absolute)."""
    if not path.is_file():  # a FIFO or device would block the import
        what = "not a regular file" if path.exists() else "no such file"
        raise ValueError(f"controller.entry: {what} {str(path)!r}")
    name = f"fwa_mj_user_{abs(hash(str(path.resolve())))}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"controller.entry: cannot import {str(path)!r}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except KeyboardInterrupt:
        del sys.modules[name]
        raise
    except BaseException as exc:  # noqa: B036 - the user's file failed to import (or called
        # sys.exit): say so, with its error
        del sys.modules[name]
        raise ValueError(f"controller.entry: importing {str(path)!r} failed: "
                         f"{type(exc).__name__}: {exc}") from exc
    return module


def build(sc: Scenario, ctx: ControllerContext) -> Controller:
    c = sc.controller
    return load_custom_controller(str(c.entry), dict(c.params), ctx)


def checks(sc: Scenario, scenario_dir: Path | None) -> list[Issue]:
    entry = sc.controller.entry
    if not entry:
        return [Issue("controller.entry",
                      "expected 'package.module:Class' for kind custom, got nothing")]
    file = entry.rpartition(":")[0]
    if file.endswith(".py"):  # checked without importing it (README "Security")
        path = Path(file)
        if not path.is_absolute():
            path = (scenario_dir if scenario_dir is not None else Path.cwd()) / path
        if not path.is_file():
            what = "is not a regular file" if path.exists() else "does not exist"
            return [Issue("controller.entry", f"expected a Python file, got {str(path)!r}, "
                                              f"which {what}")]
    return []


def resolve(sc: Scenario, scenario_dir: Path | None) -> Scenario:
    """'file.py:Class' relative to the scenario: made absolute, so the resolved scenario (and
    its manifest) fly from anywhere."""
    entry = sc.controller.entry
    if not entry or ":" not in entry:
        return sc
    file, _, cls = entry.rpartition(":")
    if not file.endswith(".py") or Path(file).is_absolute():
        return sc
    base = scenario_dir if scenario_dir is not None else Path.cwd()
    resolved = f"{(base / file).resolve()}:{cls}"
    return dataclasses.replace(sc, controller=sc.controller.with_settings("custom",
                                                                          entry=resolved))


def input_files(sc: Scenario) -> list[Path]:
    """The controller's .py file when the entry names one (an importable module is recorded by
    its name in the resolved scenario; its files belong to an installed package)."""
    entry = sc.controller.entry
    if not entry or ":" not in entry:
        return []
    file = entry.rpartition(":")[0]
    return [Path(file)] if file.endswith(".py") else []


register_controller(ControllerComponent(
    name="custom", doc="your own controller class, named by controller.entry",
    settings=CustomSettings, build=build, checks=checks, resolve=resolve,
    metrics=lambda res, win: {"eso": eso_metrics(res, win)}, metrics_doc=ESO_DOC,
    code=lambda sc: sc.controller.entry, input_files=input_files, compare_by_default=False,
    output=lambda sc: str(sc.controller.output), output_key="controller.output"))
