"""The names a component's command of `fwa-mj` may take (:mod:`fwa_mj.commands`).

A module of its own, importing nothing of the package: the registry checks a component's
command names when it registers (:mod:`fwa_mj.registry`), and :mod:`fwa_mj.commands`, which
loads scenarios, sits above the registry.
"""

from __future__ import annotations

import re

__all__ = ["BUILTIN_COMMANDS", "command_name_problem"]

#: the command line's own commands (fwa_mj/cli/): no component may declare one of these names
BUILTIN_COMMANDS = ("run", "validate", "compare", "sweep", "view", "report", "export", "list",
                    "schema")

_NAME = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")


def command_name_problem(name: str) -> str | None:
    """Why `name` cannot be a component's command, or None when it can."""
    if not _NAME.fullmatch(name):
        return (f"command name {name!r}: expected lower-case letters and digits, words joined "
                f"by single hyphens (such as 'trim' or 'wind-tunnel')")
    if name in BUILTIN_COMMANDS:
        return f"command name {name!r} is a built-in command of fwa-mj"
    return None
