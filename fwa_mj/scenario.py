"""Strict scenario loading: YAML file -> validated, frozen :class:`~fwa_mj.config.Scenario`.

Safe YAML only; aliases, duplicate keys and tags are refused; unknown keys are refused with the
nearest valid key suggested; every number must be finite and in range; cross-field checks
(Nc <= Np, each LADRC channel's discrete closed loop stable, a whole number of plant sub-steps)
run after the fields. Every problem in a file is reported at once, each naming the file, the key
path, what was expected and what was found.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from fwa_mj.config import ComponentSlot, Scenario
from fwa_mj.paths import scenarios_dir
from fwa_mj.registry import (
    CONTROLLERS,
    PLANTS,
    controller_component,
    estimator_component,
    plant_component,
)
from fwa_mj.schema import ConfigError, Issue, build

__all__ = ["load_scenario", "scenario_from_dict", "scenario_to_dict", "ConfigError",
           "MAX_FILE_BYTES", "resolve_model_path", "find_scenario", "get_dotted",
           "split_dotted", "HEADLINE", "json_issues", "MAX_DEPTH", "parse_yaml_text"]

MAX_FILE_BYTES = 1_000_000
HEADLINE = "paper_spiral_disturbed"


#: deepest nesting of mappings and lists a scenario file may have (the schema's deepest key
#: is 5 levels down; PyYAML's composer recurses, so a file of 10^5 brackets would overflow)
MAX_DEPTH = 32
_TAG_PREFIX = "tag:yaml.org,2002:"


def _refuse(problem: str, mark: Any) -> yaml.constructor.ConstructorError:
    return yaml.constructor.ConstructorError(None, None, problem, mark)


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader with the rules of README "Scenario files" (docs/design.md, "Hostile input"):
    aliases, explicit tags (``!!float``, ``!!binary``, ``!x``...), merge keys (``<<``),
    duplicate keys, keys that are not strings, nesting deeper than :data:`MAX_DEPTH`,
    sexagesimal numbers (YAML 1.1 ``1:30`` = 90) and YAML 1.1 octal (``010`` = 8) are refused;
    YAML 1.1 dates (``2024-01-01``) are read as the plain strings they look like."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # type: ignore[override]
        event = self.peek_event()
        if self.check_event(yaml.AliasEvent):
            raise _refuse("aliases (*name) are not allowed in scenario files", event.start_mark)
        tag = getattr(event, "tag", None)
        if tag is not None:
            raise _refuse(f"YAML tags ({tag}) are not allowed in scenario files: write the "
                          f"value plainly (a number, a quoted string, a list)", event.start_mark)
        nested = self.check_event(yaml.MappingStartEvent, yaml.SequenceStartEvent)
        if nested:
            self._depth += 1
            if self._depth > MAX_DEPTH:
                raise _refuse(f"nesting deeper than {MAX_DEPTH} levels is not allowed in "
                              f"scenario files", event.start_mark)
        try:
            return super().compose_node(parent, index)
        finally:
            if nested:
                self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            if key_node.tag == _TAG_PREFIX + "merge":
                raise _refuse("merge keys (<<) are not allowed in scenario files: write the "
                              "keys out", key_node.start_mark)
            if not isinstance(key_node, yaml.ScalarNode):
                raise _refuse(f"expected a key that is a string, got a "
                              f"{'mapping' if isinstance(key_node, yaml.MappingNode) else 'list'}"
                              f"", key_node.start_mark)
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, str):
                raise _refuse(f"expected a key that is a string, got {key_node.value!r}, which "
                              f"YAML reads as the {type(key).__name__} {key!r}; quote it",
                              key_node.start_mark)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    "while reading a mapping", node.start_mark,
                    f"duplicate key {key!r} (first at line {seen[key].line + 1})",
                    key_node.start_mark)
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node: Any) -> int:
        text = str(node.value).replace("_", "").lstrip("+-")
        if ":" in text:
            raise _refuse(f"sexagesimal numbers ({node.value}, YAML 1.1 base 60) are not "
                          f"allowed: write the value in decimal, or quote it", node.start_mark)
        if len(text) > 1 and text[0] == "0" and text[1].isdigit():
            raise _refuse(f"{node.value}: a number with a leading zero is octal in YAML 1.1; "
                          f"write it without the zero (or 0o... for octal)", node.start_mark)
        return int(super().construct_yaml_int(node))

    def construct_yaml_float(self, node: Any) -> float:
        if ":" in str(node.value):
            raise _refuse(f"sexagesimal numbers ({node.value}, YAML 1.1 base 60) are not "
                          f"allowed: write the value in decimal, or quote it", node.start_mark)
        return float(super().construct_yaml_float(node))

    def construct_timestamp_as_str(self, node: Any) -> str:
        return str(self.construct_scalar(node))


_StrictLoader.add_constructor(_TAG_PREFIX + "int", _StrictLoader.construct_yaml_int)
_StrictLoader.add_constructor(_TAG_PREFIX + "float", _StrictLoader.construct_yaml_float)
_StrictLoader.add_constructor(_TAG_PREFIX + "timestamp", _StrictLoader.construct_timestamp_as_str)


def _yaml_error(source: str, exc: yaml.YAMLError) -> ConfigError:
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    text = f"{where}{problem}" + (f" ({context})" if context else "")
    if "could not determine a constructor" in text:
        text += ": YAML tags are not allowed in scenario files"
    return ConfigError(source, [Issue("", f"not valid scenario YAML: {text}")])


def read_yaml(path: Path) -> Any:
    """Parse a scenario file strictly, raising ConfigError with the file named."""
    source = str(path)
    if not path.exists():
        raise ConfigError(source, [Issue("", "no such file")])
    if not path.is_file():
        raise ConfigError(source, [Issue("", "not a file")])
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ConfigError(source, [Issue("", f"file is {size} bytes; scenario files are "
                                             f"limited to {MAX_FILE_BYTES} bytes")])
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(source, [Issue("", f"cannot read the file: {exc}")]) from exc
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - strict SafeLoader subclass
    except yaml.YAMLError as exc:
        raise _yaml_error(source, exc) from exc
    except (RecursionError, MemoryError) as exc:  # the depth limit should stop both first
        raise ConfigError(source, [Issue("", f"not valid scenario YAML: too deeply nested or "
                                             f"too large ({type(exc).__name__})")]) from exc
    if data is None:
        raise ConfigError(source, [Issue("", "the file is empty: expected a mapping of "
                                             "scenario keys")])
    if not isinstance(data, Mapping):
        raise ConfigError(source, [Issue("", f"expected a mapping of scenario keys at the top "
                                             f"level, got a {type(data).__name__}")])
    return data


_INDEX = re.compile(r"\[(\d+)\]")


def split_dotted(dotted: str) -> list[str | int]:
    """'disturbance.force[0].amplitude' -> ['disturbance', 'force', 0, 'amplitude'].

    Raises KeyError (with a message) for an empty part or a malformed index."""
    parts: list[str | int] = []
    for piece in dotted.split("."):
        name, _, rest = piece.partition("[")
        rest = "[" + rest if rest else ""
        if not name or _INDEX.sub("", rest):
            raise KeyError(f"malformed key {dotted!r}: expected names joined by '.', each "
                           f"optionally followed by [index]")
        parts.append(name)
        parts.extend(int(i) for i in _INDEX.findall(rest))
    return parts


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Set a dotted key, creating missing mappings; a list index must name an existing item
    (KeyError otherwise: there is no default to create a list item from)."""
    keys = split_dotted(dotted)
    node: Any = data
    for i, k in enumerate(keys):
        last = i == len(keys) - 1
        if isinstance(k, int):
            if not isinstance(node, list) or k >= len(node):
                have = (f"a list of {len(node)}" if isinstance(node, list) else
                        "nothing" if node is None else "a single value")
                raise KeyError(f"index [{k}] names no item: the scenario has {have} there "
                               f"(an index only reaches items the scenario writes out)")
            if last:
                node[k] = value
            else:
                node = node[k]
            continue
        if last:
            node[k] = value
            break
        nxt = node.get(k)
        if isinstance(keys[i + 1], int):
            if isinstance(nxt, tuple):
                nxt = list(nxt)
                node[k] = nxt
        elif not isinstance(nxt, dict):
            nxt = {}
            node[k] = nxt
        node = nxt


def get_dotted(data: Any, dotted: str) -> Any:
    """The value at a dotted key (list indices allowed); KeyError when there is none."""
    node = data
    for k in split_dotted(dotted):
        if isinstance(k, int):
            if not isinstance(node, (list, tuple)) or k >= len(node):
                raise KeyError(dotted)
            node = node[k]
        elif isinstance(node, Mapping) and k in node:
            node = node[k]
        else:
            raise KeyError(dotted)
    return node


def resolve_model_path(model: str, scenario_dir: Path | None) -> Path:
    """The MJCF file a ``plant.mujoco.model`` value names (see
    :func:`fwa_mj.plants.mujoco.model.files.model_file`)."""
    from fwa_mj.plants.mujoco.model.files import model_file

    return model_file(model, scenario_dir)


def _component_checks(sc: Scenario, scenario_dir: Path | None) -> list[Issue]:
    """The load-time checks of the scenario's own plant, controller and estimator."""
    issues: list[Issue] = []
    for comp in (controller_component(sc), plant_component(sc), estimator_component(sc)):
        if comp.checks is not None:
            issues.extend(comp.checks(sc, scenario_dir))
    return issues


def _resolve(sc: Scenario, scenario_dir: Path | None) -> Scenario:
    """Every component's paths made absolute (all of them, not only the selected ones: a
    resolved scenario may be flown with another kind, as compare and sweeps do)."""
    for registry in (PLANTS, CONTROLLERS):
        for comp in registry:
            if comp.resolve is not None:
                sc = comp.resolve(sc, scenario_dir)
    return sc


def json_issues(node: Any, path: str = "") -> list[Issue]:
    """Values the manifest (strict JSON) could not hold: NaN and infinities, and anything but
    strings, numbers, booleans, null, lists and string-keyed mappings (free mappings such as
    ``controller.params`` take what YAML gives; the typed keys are checked by the schema)."""
    if isinstance(node, float) and not math.isfinite(node):
        return [Issue(path, f"expected a finite number (manifests are strict JSON), got "
                            f"{node!r}")]
    if node is None or isinstance(node, (str, bool, int, float)):
        return []
    if isinstance(node, (list, tuple)):
        return [i for k, v in enumerate(node) for i in json_issues(v, f"{path}[{k}]")]
    if isinstance(node, Mapping):
        out: list[Issue] = []
        for k, v in node.items():
            sub = f"{path}.{k}" if path else str(k)
            if not isinstance(k, str):
                out.append(Issue(sub, f"expected a string key, got {k!r}"))
            out.extend(json_issues(v, sub))
        return out
    return [Issue(path, f"expected a number, string, boolean, list or mapping, got a "
                        f"{type(node).__name__}")]


def scenario_from_dict(data: Mapping[str, Any], source: str = "<scenario>",
                       overrides: Mapping[str, Any] | None = None,
                       scenario_dir: Path | None = None) -> Scenario:
    """Validate a parsed mapping (plus dotted-key overrides) into a Scenario."""
    raw = copy.deepcopy(dict(data))
    if "name" not in raw and source not in ("<scenario>",):
        raw["name"] = Path(source).stem
    override_issues = []
    for key, value in (overrides or {}).items():
        try:
            _set_dotted(raw, key, value)
        except KeyError as exc:
            override_issues.append(Issue(key, str(exc.args[0])))
        except (AttributeError, TypeError):  # a dotted key walking into a number or string
            override_issues.append(Issue(key, "expected a key inside a section, but the "
                                              "scenario has a value there"))
    sc, issues = build(Scenario, raw)
    if sc is not None:
        issues = json_issues(scenario_to_dict(sc))
        issues += _component_checks(sc, scenario_dir)
        sc = _resolve(sc, scenario_dir)
    issues = override_issues + issues
    if issues:
        raise ConfigError(source, issues)
    assert sc is not None
    return sc


def find_scenario(name_or_path: str | Path | None) -> Path:
    """A scenario argument as a path: an existing file, or a shipped scenario's name
    (``paper_spiral``, ``faults/outliers``); None is the headline scenario."""
    if name_or_path is None:
        return scenarios_dir() / f"{HEADLINE}.yaml"
    p = Path(name_or_path)
    if p.exists() or p.suffix in (".yaml", ".yml"):
        return p
    shipped = scenarios_dir() / f"{name_or_path}.yaml"
    return shipped if shipped.exists() else p


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load and validate a scenario file, or a shipped scenario by name (as the CLI takes
    it); raises ConfigError listing every problem.

    overrides: dotted keys set before validation, e.g. ``{"plant.kind": "mujoco", "seed": 3}``.
    """
    p = find_scenario(path)
    data = read_yaml(p)
    return scenario_from_dict(data, str(p), overrides, scenario_dir=p.resolve().parent)


def scenario_to_dict(sc: Scenario) -> dict[str, Any]:
    """A plain, YAML/JSON-serialisable dict of the resolved scenario (tagged sections keep
    their `kind`)."""

    from fwa_mj.config import DISTURBANCES, REFERENCES, WIND_TERMS

    def conv(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            out: dict[str, Any] = {}
            for table in (REFERENCES, DISTURBANCES, WIND_TERMS):
                for kind, cls in table.items():
                    if type(obj) is cls:
                        out["kind"] = kind
            for f in dataclasses.fields(obj):
                if isinstance(obj, ComponentSlot) and f.name == "components":
                    for settings in obj.components.values():  # inline, as written in YAML
                        out.update(conv(settings))
                    continue
                out[f.name] = conv(getattr(obj, f.name))
            return out
        if isinstance(obj, (list, tuple)):
            return [conv(v) for v in obj]
        if isinstance(obj, dict):
            return {k: conv(v) for k, v in obj.items()}
        return obj

    result: dict[str, Any] = conv(sc)
    return result


def scenario_hash(sc: Scenario) -> str:
    """sha256 of the resolved scenario's canonical JSON."""
    blob = json.dumps(scenario_to_dict(sc), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()


def parse_yaml_text(text: str, source: str) -> Any:
    """One value written on the command line (``--set key=VALUE``), read by the same strict
    YAML reader as a scenario file: a scalar or a flow collection; ConfigError otherwise."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - strict SafeLoader subclass
    except yaml.YAMLError as exc:
        raise _yaml_error(source, exc) from exc
