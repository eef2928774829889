"""Commands that components declare (fwa_mj/commands.py, ``commands`` of a registry component):
the CLI adds them beside its own, runs them with the same exit codes and error handling, and a
name already taken is refused when the component registers, not when the parser is built."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from dataclasses import dataclass, make_dataclass
from typing import Any

import pytest

from fwa_mj.cli import BUILTINS, build_parser, main
from fwa_mj.commands import (
    BUILTIN_COMMANDS,
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    Subcommand,
    scenario_from_args,
    set_value,
)
from fwa_mj.registry import (
    CONTROLLERS,
    PLANTS,
    ControllerComponent,
    PlantComponent,
    commands,
    register_controller,
    register_plant,
)
from fwa_mj.schema import num, section


@dataclass(frozen=True)
class EchoConfig:
    gain: float = num(1.0, "a gain nobody flies", "1")


def _settings(name: str) -> type:
    """Settings of their own for each toy (a section named after it: no clashing keys)."""
    return make_dataclass(f"{name}_settings", [(name, EchoConfig, section(EchoConfig, name))],
                          frozen=True)


def _echo_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?")
    p.add_argument("--times", type=int, default=1)
    p.add_argument("--set", action="append", type=set_value)


def _echo(args: argparse.Namespace) -> int:
    sc = scenario_from_args(args, fixed={"plant.kind": "reduced"})
    for _ in range(args.times):
        print(f"echo {sc.name} on {sc.plant.kind}, {sc.duration_s:g} s")
    return EXIT_DIVERGED  # any code the command chooses is the command's exit code


ECHO = Subcommand(name="echo-scenario", help="print a scenario's name", run=_echo,
                  add_arguments=_echo_arguments, description="Print SCENARIO's name.")


def _never_built(*args: Any) -> Any:
    raise AssertionError("these components only add commands")


def _plant(name: str, *cmds: Subcommand) -> PlantComponent:
    return PlantComponent(name=name, doc="a plant that only adds commands",
                          settings=_settings(name), build=_never_built, commands=cmds)


def _controller(name: str, *cmds: Subcommand) -> ControllerComponent:
    return ControllerComponent(name=name, doc="a controller that only adds commands",
                               settings=_settings(name), build=_never_built, commands=cmds)


@pytest.fixture
def echo_plant() -> Iterator[None]:
    register_plant(_plant("echo_plant", ECHO), replace=True)
    yield
    PLANTS.remove("echo_plant")


def test_a_components_command_is_added_and_run_by_the_cli(echo_plant: None, capsys) -> None:
    assert ECHO in commands()
    assert main(["echo-scenario", "paper_altitude_step", "--times", "2",
                 "--set", "duration_s=3"]) == EXIT_DIVERGED
    out = capsys.readouterr().out.splitlines()
    assert out == ["echo paper_altitude_step on reduced, 3 s"] * 2
    with pytest.raises(SystemExit) as e:
        main(["echo-scenario", "--help"])
    assert e.value.code == 0
    shown = capsys.readouterr().out
    assert shown.startswith("usage: fwa-mj echo-scenario") and "Print SCENARIO's name." in shown
    listing = build_parser().format_help()
    assert "echo-scenario" in listing and "print a scenario's name" in listing


def test_a_components_command_has_the_clis_error_handling(echo_plant: None, capsys) -> None:
    """A ConfigError from the command is bad input (exit 2, the message, no traceback)."""
    assert main(["echo-scenario", "paper_altitude_step", "--set", "duration_s=-1"]) \
        == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "duration_s" in err and "Traceback" not in err
    assert main(["echo-scenario", "no_such_scenario"]) == EXIT_BAD_INPUT


def test_the_builtin_names_are_the_clis_own_commands(capsys) -> None:
    """BUILTIN_COMMANDS (what registration refuses) is exactly what the CLI builds itself,
    and the parser has each component's command besides."""
    assert tuple(c.name for c in BUILTINS) == BUILTIN_COMMANDS
    for command in (*BUILTINS, *commands()):
        with pytest.raises(SystemExit) as e:
            main([command.name, "--help"])
        assert e.value.code == 0
        assert capsys.readouterr().out.startswith(f"usage: fwa-mj {command.name}")


@pytest.mark.parametrize("name", BUILTIN_COMMANDS)
def test_a_command_named_as_a_builtin_is_refused_at_registration(name: str) -> None:
    clash = Subcommand(name=name, help="mine", add_arguments=_echo_arguments, run=_echo)
    with pytest.raises(ValueError, match=f"plant 'echo_plant': command name '{name}' is a "
                                         f"built-in command of fwa-mj"):
        register_plant(_plant("echo_plant", clash))
    assert "echo_plant" not in PLANTS
    with pytest.raises(ValueError, match="is a built-in command"):
        register_controller(_controller("echo_ctl", clash))
    assert "echo_ctl" not in CONTROLLERS


def test_a_command_another_component_declared_is_refused(echo_plant: None) -> None:
    with pytest.raises(ValueError, match="controller 'echo_ctl': command 'echo-scenario' is "
                                         "declared by the plant 'echo_plant' already"):
        register_controller(_controller("echo_ctl", ECHO))
    assert "echo_ctl" not in CONTROLLERS
    with pytest.raises(ValueError, match="declared by the plant 'echo_plant'"):
        register_plant(_plant("echo_other", ECHO))
    register_plant(_plant("echo_plant", ECHO), replace=True)  # its own again: not a clash
    assert [c.name for c in commands()].count("echo-scenario") == 1


@pytest.mark.parametrize("name", ["Trim", "-x", "two words", "a--b", "tail-", ""])
def test_a_command_name_must_be_a_plain_word(name: str) -> None:
    bad = Subcommand(name=name, help="mine", add_arguments=_echo_arguments, run=_echo)
    with pytest.raises(ValueError, match="expected lower-case letters and digits"):
        register_plant(_plant("echo_plant", bad))
    assert "echo_plant" not in PLANTS


def test_a_command_declared_twice_by_one_component_is_refused() -> None:
    with pytest.raises(ValueError, match="command 'echo-scenario' declared twice"):
        register_plant(_plant("echo_plant", ECHO, ECHO))
    assert "echo_plant" not in PLANTS


def test_trim_is_the_mujoco_plants_own_command() -> None:
    """`fwa-mj trim` is declared by the MuJoCo plant, not built into the CLI, so a second
    `trim` is refused with the plant named."""
    assert [c.name for c in PLANTS.get("mujoco").commands] == ["trim"]
    assert "trim" not in BUILTIN_COMMANDS and "trim" not in {c.name for c in BUILTINS}
    mine = Subcommand(name="trim", help="mine", add_arguments=_echo_arguments, run=_echo)
    with pytest.raises(ValueError, match="command 'trim' is declared by the plant 'mujoco'"):
        register_controller(_controller("echo_ctl", mine))
    assert "echo_ctl" not in CONTROLLERS
