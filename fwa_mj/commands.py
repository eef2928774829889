"""What a command of the `fwa-mj` command line is, for the code below the command line.

The CLI (:mod:`fwa_mj.cli`) is the top layer: nothing in the package imports it. A component
that adds a command of its own (``PlantComponent.commands`` and ``ControllerComponent.commands``
in :mod:`fwa_mj.registry`; the MuJoCo plant's ``trim``) declares it as a :class:`Subcommand`
and builds it from what is here, as the CLI's own commands do: the exit codes every command
ends with, and the command line's scenario overrides (--plant, --controller, --seed, --entry,
--params, --set) read into dotted keys.

Not a controller's :class:`fwa_mj.control.base.Command`: a command here is a word typed after
``fwa-mj``. Light to import (the registry checks a component's commands when it registers).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import argparse

    from fwa_mj.config import Scenario

__all__ = ["Subcommand", "BUILTIN_COMMANDS", "EXIT_OK", "EXIT_BAD_INPUT", "EXIT_DIVERGED",
           "EXIT_INTERRUPTED", "command_name_problem", "set_value", "yaml_value", "overrides",
           "scenario_from_args"]

#: how every command ends (README "When a run fails"): completed, bad input, diverged,
#: interrupted
EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130

#: the command line's own commands (fwa_mj/cli/): no component may declare one of these names
BUILTIN_COMMANDS = ("run", "validate", "compare", "sweep", "view", "report", "schema")

_NAME = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")


@dataclass(frozen=True)
class Subcommand:
    """One command of `fwa-mj`, declared by the module that owns its code.

    name: the word after ``fwa-mj`` (lower-case letters, digits, inner hyphens; not one of
    :data:`BUILTIN_COMMANDS`). help: its line in ``fwa-mj --help``. add_arguments(parser): adds
    its arguments to the argparse parser the CLI made for it. run(args) -> exit code
    (:data:`EXIT_OK`, :data:`EXIT_BAD_INPUT`, ...); a :class:`fwa_mj.schema.ConfigError`,
    :class:`fwa_mj.outputs.OutputError` or ``OSError`` it raises ends the command as bad input
    (exit 2) with the message, Ctrl-C as interrupted (130), as for every command.
    description: the text of ``fwa-mj NAME --help`` (default: help).
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None


def command_name_problem(name: str) -> str | None:
    """Why `name` cannot be a component's command, or None when it can."""
    if not _NAME.fullmatch(name):
        return (f"command name {name!r}: expected lower-case letters and digits, words joined "
                f"by single hyphens (such as 'trim' or 'wind-tunnel')")
    if name in BUILTIN_COMMANDS:
        return f"command name {name!r} is a built-in command of fwa-mj"
    return None


# ------------------------------------------------------------------ scenario overrides


def set_value(text: str) -> tuple[str, str]:
    """argparse type of --set: 'dotted.key=value' (the value parsed later, as YAML)."""
    import argparse

    key, eq, value = text.partition("=")
    if not eq or not key.strip():
        raise argparse.ArgumentTypeError(f"expected dotted.key=value, got {text!r}")
    return key.strip(), value


def yaml_value(key: str, text: str, flag: str) -> Any:
    """A --set or --params value read as a YAML scalar or flow collection (``3``, ``1e-3``,
    ``[10, 10, 12]``, ``{wn: 4}``), strictly as a scenario file is read; typing and range
    checks are the schema's."""
    import yaml

    from fwa_mj.scenario import parse_yaml_text
    from fwa_mj.schema import ConfigError, Issue

    try:
        return parse_yaml_text(text, f"{flag} {key}")
    except ConfigError as exc:
        raise ConfigError(f"{flag} {key}={text}", [Issue(key, i.message) for i in exc.issues])\
            from exc
    except yaml.YAMLError as exc:  # pragma: no cover - parse_yaml_text converts these
        raise ConfigError(flag, [Issue(key, f"not a YAML value: {exc}")]) from exc


def overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The dotted-key overrides of the command line: --plant, --controller, --seed,
    --entry, --params, then every --set in order (a later one wins). A command without one
    of these options simply has none of it."""
    from fwa_mj.schema import ConfigError, Issue

    ov: dict[str, Any] = {}
    if getattr(args, "plant", None):
        ov["plant.kind"] = args.plant
    if getattr(args, "controller", None):
        ov["controller.kind"] = args.controller
    if getattr(args, "seed", None) is not None:
        ov["seed"] = args.seed
    entry = getattr(args, "entry", None)
    if entry:
        module, colon, cls = entry.rpartition(":")
        if colon and module.endswith(".py"):  # a file: relative to here, not to the scenario
            entry = f"{Path(module).resolve()}:{cls}"
        ov["controller.entry"] = entry
        ov.setdefault("controller.kind", "custom")
    params = getattr(args, "params", None)
    if params is not None:
        value = yaml_value("controller.params", params, "--params")
        if not isinstance(value, dict):
            raise ConfigError("--params", [Issue("controller.params", (
                f"expected a mapping such as '{{wn: 4.0, zeta: 0.9}}' (YAML or JSON), got "
                f"{params!r}"))])
        ov["controller.params"] = value
    for key, text in getattr(args, "set", None) or ():
        ov[key] = yaml_value(key, text, "--set")
    return ov


def scenario_from_args(args: argparse.Namespace, *,
                       fixed: Mapping[str, Any] | None = None) -> Scenario:
    """The scenario ``args.scenario`` names (a file, a shipped scenario's name, or None: the
    headline scenario), loaded with the command line's :func:`overrides` and then `fixed`,
    which win (e.g. the plant a command works on)."""
    from fwa_mj.scenario import find_scenario, load_scenario

    return load_scenario(find_scenario(args.scenario), {**overrides(args), **(fixed or {})})
