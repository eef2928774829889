"""Declarative, strict field specifications for the scenario dataclasses.

Each config dataclass field carries a :class:`Spec` in its metadata: the value's kind, its range,
its unit and a one-line description. One generic builder (:func:`build`) turns a YAML mapping into
the frozen dataclass, checking every key and value and collecting *all* errors with their key path,
so a user sees every problem in a file at once. The README's scenario reference is generated from
the same specs (:func:`describe`), so the docs cannot drift from the code.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "Spec",
    "ConfigError",
    "Issue",
    "num",
    "integer",
    "vec",
    "flag",
    "points",
    "choice",
    "text",
    "section",
    "tagged",
    "tagged_list",
    "mapping",
    "component_kind",
    "component_settings",
    "build",
    "describe",
    "typename",
    "as_number",
    "json_schema",
    "JSON_SCHEMA_DIALECT",
]


@dataclass(frozen=True)
class Issue:
    """One problem in a scenario: where (key path) and what."""

    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class ConfigError(ValueError):
    """All problems found in one scenario file, reported together."""

    def __init__(self, source: str, issues: Sequence[Issue]):
        self.source = source
        self.issues = list(issues)
        lines = [f"{source}: {issue}" for issue in self.issues]
        super().__init__("\n".join(lines))


@dataclass(frozen=True)
class Spec:
    """What one field accepts.

    kind: 'float', 'int', 'vec', 'bool', 'choice', 'str', 'section', 'tagged', 'tagged_list',
    'mapping', 'components'. lo/hi bound numbers (and every vector element); lo_open/hi_open
    make the bound strict. nullable admits YAML null (meaning "derive it", documented per
    field). registry: for a 'choice' whose options are the names registered there, and for
    'components' (the registered components' settings, whose fields sit inline in the section).
    """

    kind: str
    doc: str = ""
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    size: int | None = None
    broadcast: bool = False
    options: tuple[str, ...] = ()
    nullable: bool = False
    cls: Any = None
    variants: Mapping[str, Any] | None = None
    registry: Any = None

    def choices(self) -> tuple[str, ...]:
        """The names a 'choice' accepts (a registry's names are read when asked)."""
        return tuple(self.registry.names()) if self.registry is not None else self.options


def _f(default: Any, spec: Spec) -> Any:
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults are not allowed: use tuples")
    return field(default=default, metadata={"spec": spec})


def num(default: float | None, doc: str, unit: str = "", *, lo: float | None = None,
        hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
        nullable: bool = False) -> Any:
    """A finite real number."""
    return _f(default, Spec("float", doc, unit, lo, hi, lo_open, hi_open, nullable=nullable))


def integer(default: int | None, doc: str, unit: str = "", *, lo: int | None = None,
            hi: int | None = None, nullable: bool = False) -> Any:
    """A whole number (10.0 is refused: a horizon is a count)."""
    return _f(default, Spec("int", doc, unit, lo, hi, nullable=nullable))


def vec(default: tuple[float, ...] | None, doc: str, unit: str = "", *, size: int = 3,
        lo: float | None = None, hi: float | None = None, lo_open: bool = False,
        broadcast: bool = True, nullable: bool = False) -> Any:
    """A fixed-size vector of finite numbers; a single number is broadcast when allowed."""
    return _f(default, Spec("vec", doc, unit, lo, hi, lo_open, size=size, broadcast=broadcast,
                            nullable=nullable))


def points(default: tuple[tuple[float, ...], ...], doc: str, unit: str = "", *,
           size: int = 3, min_count: int = 2) -> Any:
    """A list of at least `min_count` vectors of `size` finite numbers (waypoints)."""
    return _f(default, Spec("points", doc, unit, lo=float(min_count), size=size))


def flag(default: bool, doc: str) -> Any:
    """true or false (YAML booleans only; 'yes' strings and 0/1 are refused)."""
    return _f(default, Spec("bool", doc))


def choice(default: str, doc: str, options: Sequence[str]) -> Any:
    """One of a fixed set of names."""
    return _f(default, Spec("choice", doc, options=tuple(options)))


def text(default: str | None, doc: str, *, nullable: bool = False) -> Any:
    """Free text (names, entry points)."""
    return _f(default, Spec("str", doc, nullable=nullable))


def section(cls: Any, doc: str) -> Any:
    """A nested config section; omitted means all its defaults."""
    return field(default_factory=cls, metadata={"spec": Spec("section", doc, cls=cls)})


def tagged(default_factory: Callable[[], Any] | None, doc: str, variants: Mapping[str, Any],
           *, nullable: bool = False) -> Any:
    """A section whose `kind:` key selects one of several dataclasses."""
    spec = Spec("tagged", doc, variants=dict(variants), nullable=nullable)
    if default_factory is None:
        return field(default=None, metadata={"spec": spec})
    return field(default_factory=default_factory, metadata={"spec": spec})


def tagged_list(doc: str, variants: Mapping[str, Any]) -> Any:
    """A list of tagged sections (summed, e.g. disturbance terms)."""
    return field(default=(), metadata={"spec": Spec("tagged_list", doc, variants=dict(variants))})


def mapping(doc: str) -> Any:
    """A free-form mapping passed through (a custom controller's own parameters)."""
    return field(default_factory=dict, metadata={"spec": Spec("mapping", doc)})


def component_kind(default: str, doc: str, registry: Any) -> Any:
    """The name of a registered component (:mod:`fwa_mj.registry`): the options are whatever
    is registered when the scenario is read."""
    return _f(default, Spec("choice", doc, registry=registry))


def component_settings(registry: Any, doc: str) -> Any:
    """Every registered component's settings, keyed by component name. Their fields are
    written inline in the enclosing section (``controller.mpc``, ``plant.mujoco``): the
    builder gives each component the keys its settings declare."""
    def defaults() -> dict[str, Any]:
        return {comp.name: comp.settings() for comp in registry}

    return field(default_factory=defaults,
                 metadata={"spec": Spec("components", doc, registry=registry)})


# --------------------------------------------------------------------------------------------
# building


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def typename(value: Any) -> str:
    """How an error message names a value it got: null, the string 'x', a list of 3, ..."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, int):
        return repr(value)
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    return type(value).__name__


def as_number(value: Any) -> float | None:
    """A YAML number, or a string YAML 1.1 failed to read as one ('1e-3' without a dot)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        text = value.strip()
        if not _NUMBER_RE.fullmatch(text):  # no '١٢', '1_0', 'nan': float() would take them
            return None
        return float(text)
    return None



def _num_text(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def _range_text(spec: Spec) -> str:
    parts = []
    if spec.lo is not None:
        parts.append(f"{'>' if spec.lo_open else '>='} {_num_text(spec.lo)}")
    if spec.hi is not None:
        parts.append(f"{'<' if spec.hi_open else '<='} {_num_text(spec.hi)}")
    return " and ".join(parts)


def _check_range(x: float, spec: Spec) -> bool:
    if spec.lo is not None and (x <= spec.lo if spec.lo_open else x < spec.lo):
        return False
    return not (spec.hi is not None and (x >= spec.hi if spec.hi_open else x > spec.hi))


def _number(value: Any, spec: Spec, path: str, issues: list[Issue], what: str) -> float | None:
    x = as_number(value)
    rng = _range_text(spec)
    expected = f"expected {what}" + (f" {rng}" if rng else "") + (
        f" ({spec.unit})" if spec.unit else "")
    if x is None:
        issues.append(Issue(path, f"{expected}, got {typename(value)}"))
        return None
    if not math.isfinite(x):
        issues.append(Issue(path, f"{expected}, got {typename(x)}"))
        return None
    if not _check_range(x, spec):
        issues.append(Issue(path, f"{expected}, got {x:g}"))
        return None
    return x


def _value(value: Any, spec: Spec, path: str, issues: list[Issue]) -> Any:
    if value is None:
        if spec.nullable:
            return None
        issues.append(Issue(path, "expected a value, got null"))
        return None
    kind = spec.kind
    if kind == "float":
        return _number(value, spec, path, issues, "a finite number")
    if kind == "int":
        x = _number(value, spec, path, issues, "a whole number")
        if x is None:
            return None
        if isinstance(value, float) or (isinstance(value, str) and not value.strip().lstrip(
                "+-").isdigit()) or x != int(x):
            issues.append(Issue(path, f"expected a whole number, got {typename(value)}"))
            return None
        return int(x)
    if kind == "vec":
        size = spec.size or 3
        if not isinstance(value, (list, tuple)):
            if spec.broadcast and as_number(value) is not None:
                x = _number(value, spec, path, issues, "a finite number")
                return None if x is None else (x,) * size
            issues.append(Issue(path, f"expected a list of {size} finite numbers"
                                      f"{' or one number' if spec.broadcast else ''}, "
                                      f"got {typename(value)}"))
            return None
        if len(value) != size:
            issues.append(Issue(path, f"expected a list of {size} numbers, got {len(value)}"))
            return None
        out = [_number(v, spec, _join(path, i), issues, "a finite number")
               for i, v in enumerate(value)]
        return None if any(v is None for v in out) else tuple(out)
    if kind == "points":
        n_min = int(spec.lo or 0)
        if not isinstance(value, (list, tuple)) or len(value) < n_min:
            issues.append(Issue(path, f"expected a list of at least {n_min} points, got "
                                      f"{typename(value)}"))
            return None
        elem = Spec("vec", size=spec.size, broadcast=False)
        pts = [_value(v, elem, _join(path, i), issues) for i, v in enumerate(value)]
        return None if any(p is None for p in pts) else tuple(pts)
    if kind == "bool":
        if not isinstance(value, bool):
            issues.append(Issue(path, f"expected true or false, got {typename(value)}"))
            return None
        return value
    if kind == "choice":
        options = spec.choices()
        if not isinstance(value, str) or value not in options:
            hint = _suggest(str(value), options)
            issues.append(Issue(path, f"expected one of {', '.join(options)}, got "
                                      f"{typename(value)}{hint}"))
            return None
        return value
    if kind == "str":
        if not isinstance(value, str) or not value.strip():
            issues.append(Issue(path, f"expected a non-empty string, got {typename(value)}"))
            return None
        return value
    if kind == "mapping":
        if not isinstance(value, Mapping):
            issues.append(Issue(path, f"expected a mapping, got {typename(value)}"))
            return None
        return dict(value)
    if kind == "section":
        return _build(spec.cls, value, path, issues)
    if kind == "tagged":
        return _tagged(value, spec, path, issues)
    if kind == "tagged_list":
        items = value if isinstance(value, (list, tuple)) else None
        if items is None:
            if isinstance(value, Mapping):
                items = [value]  # a single term may be written without the list
            else:
                issues.append(Issue(path, f"expected a list of sections, got {typename(value)}"))
                return None
        built = [_tagged(v, spec, _join(path, i), issues) for i, v in enumerate(items)]
        return None if any(b is None for b in built) else tuple(built)
    raise AssertionError(f"unknown spec kind {kind}")


def _suggest(word: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _tagged(value: Any, spec: Spec, path: str, issues: list[Issue]) -> Any:
    variants = spec.variants or {}
    if not isinstance(value, Mapping):
        issues.append(Issue(path, f"expected a mapping with a 'kind' key, got {typename(value)}"))
        return None
    kind = value.get("kind")
    if not isinstance(kind, str) or kind not in variants:
        found = "nothing" if kind is None else typename(kind)
        hint = _suggest(str(kind), list(variants))
        issues.append(Issue(_join(path, "kind"),
                            f"expected one of {', '.join(variants)}, got {found}{hint}"))
        return None
    rest = {k: v for k, v in value.items() if k != "kind"}
    return _build(variants[kind], rest, path, issues, extra_keys=("kind",))


def _inline_components(cls: Any) -> tuple[str | None, Any, dict[str, str]]:
    """(field name, registry, {key: component name}) of cls's 'components' field, or
    (None, None, {}) when it has none."""
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("spec")
        if spec is not None and spec.kind == "components":
            owner = {k.name: comp.name for comp in spec.registry
                     for k in dataclasses.fields(comp.settings) if "spec" in k.metadata}
            return f.name, spec.registry, owner
    return None, None, {}


def _build(cls: Any, data: Any, path: str, issues: list[Issue],
           extra_keys: Sequence[str] = ()) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        issues.append(Issue(path, f"expected a mapping, got {typename(data)}"))
        return None
    inline, registry, owner = _inline_components(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)
              if "spec" in f.metadata and f.name != inline}
    valid = list(fields) + list(owner)
    for key in data:
        if not isinstance(key, str):
            issues.append(Issue(_join(path, str(key)), "keys must be strings"))
        elif key not in fields and key not in owner:
            hint = _suggest(key, valid + list(extra_keys))
            issues.append(Issue(_join(path, key), f"unknown key{hint}; valid keys: "
                                                  f"{', '.join(valid)}"))
    kwargs: dict[str, Any] = {}
    ok = True
    for name, f in fields.items():
        if name not in data:
            continue
        n_before = len(issues)
        v = _value(data[name], f.metadata["spec"], _join(path, name), issues)
        if len(issues) > n_before:
            ok = False
        else:
            kwargs[name] = v
    if inline is not None:
        settings: dict[str, Any] = {}
        for component in registry:
            mine = {k: v for k, v in data.items() if owner.get(k) == component.name}
            n_before = len(issues)
            built = _build(component.settings, mine, path, issues)
            ok = ok and len(issues) == n_before
            settings[component.name] = built
        kwargs[inline] = settings
    if not ok:
        return None
    try:
        obj = cls(**kwargs)
    except (ValueError, TypeError) as exc:  # a class-level cross-field check
        issues.append(Issue(path, str(exc)))
        return None
    check = getattr(obj, "check", None)
    if check is not None:
        for sub, message in check():
            issues.append(Issue(_join(path, sub) if sub else path, message))
    return obj


def build(cls: Any, data: Any, path: str = "") -> tuple[Any, list[Issue]]:
    """Build `cls` from `data`, returning the object (None on error) and every issue found."""
    issues: list[Issue] = []
    obj = _build(cls, data, path, issues)
    return (obj if not issues else None), issues


def _yaml_default(value: Any) -> str:
    """A default as it would be written in YAML."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_yaml_default(v) for v in value) + "]"
    return str(value)


def describe(cls: Any, prefix: str = "", note: str = "") -> list[tuple[str, str, str, str]]:
    """Rows (key path, default, unit/range, description) for the docs, recursively. A
    component's inline settings are described with the component's name in front."""
    rows: list[tuple[str, str, str, str]] = []
    for f in dataclasses.fields(cls):
        spec: Spec | None = f.metadata.get("spec")
        if spec is None:
            continue
        key = _join(prefix, f.name)
        doc = note + spec.doc
        if spec.kind == "components":
            for comp in spec.registry:
                rows.extend(describe(comp.settings, prefix, f"({comp.name}) "))
            continue
        if spec.kind == "section":
            rows.append((key, "", "section", doc))
            rows.extend(describe(spec.cls, key))
            continue
        if spec.kind in ("tagged", "tagged_list"):
            rows.append((key, "", "section, `kind:` " + " / ".join(spec.variants or {}), doc))
            for name, vcls in (spec.variants or {}).items():
                sub = f"{key}[kind={name}]" if spec.kind == "tagged" else f"{key}[].{name}"
                rows.extend(describe(vcls, sub))
            continue
        default = f.default if f.default is not dataclasses.MISSING else "{}"
        unit = spec.unit
        rng = _range_text(spec)
        if spec.kind == "choice":
            unit = " / ".join(spec.choices())
        elif rng:
            unit = f"{unit}, {rng}" if unit else rng
        rows.append((key, _yaml_default(default), unit, doc))
    return rows


# --------------------------------------------------------------------------------------------
# JSON Schema export

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"

#: what :func:`as_number` reads from a string: YAML 1.1 leaves '1e-3' (no dot) a string
_NUMBER_TEXT = r"^\s*[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?\s*$"
_INTEGER_TEXT = r"^\s*[+-]?[0-9]+\s*$"
#: the same rule for the loader (README "Scenario files"): ASCII decimal digits with an
#: optional sign, point and exponent, nothing else
_NUMBER_RE = re.compile(_NUMBER_TEXT, re.ASCII)


def _json_default(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_json_default(v) for v in value]
    return value


def _bounds(spec: Spec) -> dict[str, float]:
    out: dict[str, float] = {}
    if spec.lo is not None:
        out["exclusiveMinimum" if spec.lo_open else "minimum"] = spec.lo
    if spec.hi is not None:
        out["exclusiveMaximum" if spec.hi_open else "maximum"] = spec.hi
    return out


#: the ``$defs`` entries of the string forms, referred to by every number
_TEXT_DEFS = {"number_text": {"type": "string", "pattern": _NUMBER_TEXT,
                              "description": "a number YAML 1.1 read as a string (1e-3)"},
              "integer_text": {"type": "string", "pattern": _INTEGER_TEXT}}


def _number_schema(spec: Spec, kind: str = "number") -> dict[str, Any]:
    """A number in range, or the string form the loader also reads (range checked at load)."""
    text = "number_text" if kind == "number" else "integer_text"
    return {"anyOf": [{"type": kind, **_bounds(spec)}, {"$ref": f"#/$defs/{text}"}]}


def _annotate(out: dict[str, Any], spec: Spec) -> dict[str, Any]:
    rng = _range_text(spec) if spec.kind in ("float", "int", "vec") else ""
    extra = ", ".join(p for p in (spec.unit, rng) if p)
    if spec.doc or extra:
        out["description"] = spec.doc + (f" ({extra})" if extra else "")
    if spec.unit:
        out["x-unit"] = spec.unit
    return out


class _JsonSchemaWriter:
    """Turns the specs of a config dataclass into JSON Schema, one ``$defs`` entry per class."""

    def __init__(self) -> None:
        self.defs: dict[str, Any] = dict(_TEXT_DEFS)
        self._names: dict[Any, str] = {}

    def ref(self, cls: Any, kind: str | None = None) -> dict[str, Any]:
        """A reference to cls's object schema; kind: the `kind:` a tagged variant carries."""
        key = (cls, kind)
        if key not in self._names:
            name = cls.__name__ if kind is None else f"{cls.__name__}.{kind}"
            if name in self.defs:
                raise AssertionError(f"two config classes export as {name}")
            self._names[key] = name
            self.defs[name] = {}  # placeholder: recursion through the same class ends here
            self.defs[name] = self.object(cls, kind)
        return {"$ref": f"#/$defs/{self._names[key]}"}

    def object(self, cls: Any, kind: str | None = None) -> dict[str, Any]:
        props: dict[str, Any] = {}
        required: list[str] = []
        if kind is not None:
            props["kind"] = {"const": kind}
            required.append("kind")
        must = tuple(getattr(cls, "required_keys", ()))
        for f in dataclasses.fields(cls):
            spec: Spec | None = f.metadata.get("spec")
            if spec is None:
                continue
            if spec.kind == "components":  # every component's keys, inline (see _build)
                for comp in spec.registry:
                    for g in dataclasses.fields(comp.settings):
                        sub: Spec | None = g.metadata.get("spec")
                        if sub is not None:
                            props[g.name] = self.field(g, sub, f"({comp.name}) ")
                continue
            has_default = f.default is not dataclasses.MISSING
            needed = f.name in must or (has_default and f.default is None and not spec.nullable)
            props[f.name] = self.field(f, spec, "", nullable=spec.nullable and not needed)
            if needed:
                required.append(f.name)
        required.extend(n for n in must if n not in required)  # e.g. read by a loader itself
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        out: dict[str, Any] = {"type": "object", "properties": props,
                               "additionalProperties": False}
        if doc:
            out["description"] = " ".join(doc.split())
        if required:
            out["required"] = required
        return out

    def field(self, f: dataclasses.Field[Any], spec: Spec, note: str, *,
              nullable: bool | None = None) -> dict[str, Any]:
        out = self.value(spec)
        if spec.nullable if nullable is None else nullable:
            out = {"anyOf": [out, {"type": "null"}]}
        out = {**out}
        _annotate(out, spec)
        if note:
            out["description"] = note + out.get("description", "")
        if f.default is not dataclasses.MISSING and f.default is not None:
            out["default"] = _json_default(f.default)
        return out

    def value(self, spec: Spec) -> dict[str, Any]:
        kind = spec.kind
        if kind == "float":
            return _number_schema(spec)
        if kind == "int":
            return _number_schema(spec, "integer")
        if kind == "vec":
            size = spec.size or 3
            arr = {"type": "array", "items": _number_schema(spec), "minItems": size,
                   "maxItems": size}
            return {"anyOf": [arr, _number_schema(spec)]} if spec.broadcast else arr
        if kind == "points":
            elem = Spec("vec", size=spec.size, broadcast=False)
            return {"type": "array", "minItems": int(spec.lo or 0), "items": self.value(elem)}
        if kind == "bool":
            return {"type": "boolean"}
        if kind == "choice":
            return {"enum": list(spec.choices())}
        if kind == "str":
            return {"type": "string", "pattern": r"\S"}
        if kind == "mapping":
            return {"type": "object"}
        if kind == "section":
            return self.ref(spec.cls)
        if kind in ("tagged", "tagged_list"):
            one = {"oneOf": [self.ref(vcls, name) for name, vcls in (spec.variants or {}).items()]}
            if kind == "tagged":
                return one
            return {"anyOf": [{"type": "array", "items": one}, one]}  # a single term: no list
        raise AssertionError(f"unknown spec kind {kind}")


def json_schema(cls: Any, *, title: str, schema_id: str | None = None) -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) of the YAML files :func:`build` reads into `cls`.

    Generated from the same specs as the loader: every key with its type, range (``minimum``,
    ``exclusiveMinimum``, ...), unit (in the description and as ``x-unit``), default and
    description; sections closed to unknown keys; a ``kind:``-tagged section as a ``oneOf`` of
    its variants; a 'components' field's settings inline, every registered component's keys
    (as the builder accepts them). Required: keys in a class's ``required_keys`` and keys with
    no default value (None, not nullable). What the schema cannot say (cross-field checks such
    as Nc <= Np) is still checked by the loader only.
    """
    writer = _JsonSchemaWriter()
    root = writer.object(cls)
    out: dict[str, Any] = {"$schema": JSON_SCHEMA_DIALECT}
    if schema_id:
        out["$id"] = schema_id
    out["title"] = title
    out.update(root)
    out["$defs"] = writer.defs
    return out
