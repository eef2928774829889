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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

# the naming rule lives below the registry, which checks it (this module loads scenarios)
from fwa_mj.command_names import BUILTIN_COMMANDS, command_name_problem

if TYPE_CHECKING:
    import argparse

    from fwa_mj.config import Scenario

__all__ = ["Subcommand", "BUILTIN_COMMANDS", "EXIT_OK", "EXIT_BAD_INPUT", "EXIT_DIVERGED",
           "EXIT_INTERRUPTED", "command_name_problem", "set_value", "yaml_value", "overrides",
           "scenario_from_args", "refuse_unused", "entry_value"]

#: how every command ends (README "When a run fails"): completed, bad input, diverged,
#: interrupted
EXIT_OK, EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130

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


def entry_value(entry: str) -> str:
    """--entry as the scenario holds it: a file relative to here (not to the scenario) made
    absolute, a module path as given."""
    module, colon, cls = entry.rpartition(":")
    if colon and module.endswith(".py"):
        return f"{Path(module).resolve()}:{cls}"
    return entry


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
        ov["controller.entry"] = entry_value(entry)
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


def refuse_unused(pairs: Sequence[tuple[str, bool, str]]) -> None:
    """Options that would be accepted and ignored are bad input (docs/design.md, "Hostile
    input"): each (option, given without what it needs, what it needs) that holds raises
    ConfigError naming the option."""
    from fwa_mj.schema import ConfigError, Issue

    for option, unused, needs in pairs:
        if unused:
            raise ConfigError(option, [Issue("", (
                f"works only with {needs}; without it the option would be accepted and "
                f"ignored"))])


def scenario_from_args(args: argparse.Namespace, *,
                       fixed: Mapping[str, Any] | None = None) -> Scenario:
    """The scenario ``args.scenario`` names (a file, a shipped scenario's name, or None: the
    headline scenario), loaded with the command line's :func:`overrides` and then `fixed`,
    which win (e.g. the plant a command works on)."""
    from fwa_mj.scenario import find_scenario, load_scenario

    return load_scenario(find_scenario(args.scenario), {**overrides(args), **(fixed or {})})
