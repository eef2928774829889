"""`fwa-mj schema` (issue #13 item 8): the exported JSON Schema agrees with the loader.

Every shipped scenario and sweep validates against it; files the loader refuses for a reason a
schema can state (unknown key, wrong type, out of range, unknown kind, missing key) are refused
by the schema too; every key the README's generated reference lists is in the schema with the
same default."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from fwa_mj.cli import main
from fwa_mj.config import Scenario
from fwa_mj.scenario import ConfigError, load_scenario
from fwa_mj.schema import _yaml_default, describe, json_schema
from fwa_mj.sweep import load_sweep
from fwa_mj.sweep.study import sweep_json_schema

REPO = Path(__file__).resolve().parent.parent
SCEN = REPO / "scenarios"
SCENARIO_FILES = sorted(p for p in SCEN.rglob("*.yaml") if "sweeps" not in p.parts)
SWEEP_FILES = sorted((SCEN / "sweeps").glob("*.yaml"))


def _cli_schema(capsys: pytest.CaptureFixture[str], *extra: str) -> dict[str, Any]:
    assert main(["schema", *extra]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def scenario_validator() -> jsonschema.Draft202012Validator:
    schema = json_schema(Scenario, title="fwa-mj scenario file")
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_cli_prints_the_same_schemas(capsys: pytest.CaptureFixture[str]) -> None:
    s = _cli_schema(capsys)
    assert s["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert s == json.loads(json.dumps(json_schema(Scenario, title="fwa-mj scenario file")))
    sw = _cli_schema(capsys, "--sweep")
    jsonschema.Draft202012Validator.check_schema(sw)
    assert sw["required"] == ["scenario"] and "sampling" in sw["properties"]


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: str(p.relative_to(SCEN)))
def test_every_shipped_scenario_validates(path: Path,
                                          scenario_validator: jsonschema.Validator) -> None:
    load_scenario(path)  # the loader takes it
    errors = [e.message for e in scenario_validator.iter_errors(yaml.safe_load(path.read_text()))]
    assert not errors, errors


@pytest.mark.parametrize("path", SWEEP_FILES, ids=lambda p: p.name)
def test_every_shipped_sweep_validates(path: Path) -> None:
    load_sweep(path)
    v = jsonschema.Draft202012Validator(sweep_json_schema())
    errors = [e.message for e in v.iter_errors(yaml.safe_load(path.read_text()))]
    assert not errors, errors


REF = {"reference": {"kind": "step"}}
BAD_SCENARIOS = {
    "unknown key": {**REF, "controler": {"kind": "pid"}},
    "unknown nested key": {**REF, "controller": {"ladrc": {"w0": 30}}},
    "out of range": {**REF, "duration_s": -1},
    "open bound": {**REF, "aircraft": {"mass_kg": 0}},
    "not a number": {**REF, "aircraft": {"mass_kg": "heavy"}},
    "vector size": {**REF, "initial": {"position_m": [1, 2]}},
    "unknown kind": {"reference": {"kind": "spiral"}},
    "missing reference": {"name": "x"},
    "boolean as string": {**REF, "plant": {"mujoco": {"flapping": {"hold": "yes"}}}},
    "unknown plant": {**REF, "plant": {"kind": "jet"}},
    "too few waypoints": {"reference": {"kind": "waypoints", "points_m": [[0, 0, 0]]}},
    "whole number": {**REF, "controller": {"mpc": {"Np": "ten"}}},
    "null not allowed": {**REF, "seed": None},
}


@pytest.mark.parametrize("case", list(BAD_SCENARIOS))
def test_bad_files_are_refused_by_loader_and_schema(case: str, tmp_path: Path,
                                                    scenario_validator: jsonschema.Validator
                                                    ) -> None:
    data = BAD_SCENARIOS[case]
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError):
        load_scenario(f)
    assert not scenario_validator.is_valid(data)
    assert main(["validate", str(f)]) == 2


def test_yaml11_number_strings_are_accepted_by_both(tmp_path: Path,
                                                    scenario_validator: jsonschema.Validator
                                                    ) -> None:
    text = "reference: {kind: step}\ncontroller: {mpc: {eps_abs: 1e-6}}\n"
    data = yaml.safe_load(text)
    assert isinstance(data["controller"]["mpc"]["eps_abs"], str)  # PyYAML is YAML 1.1
    f = tmp_path / "ok.yaml"
    f.write_text(text)
    load_scenario(f)
    assert scenario_validator.is_valid(data)


def _resolve(schema: dict[str, Any], node: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        node = schema["$defs"][node["$ref"].rsplit("/", 1)[1]]
    return node


def _objects(schema: dict[str, Any], node: dict[str, Any]) -> list[dict[str, Any]]:
    """The object schemas a property schema can be (through $ref, anyOf, oneOf, items)."""
    node = _resolve(schema, node)
    if node.get("type") == "object" and "properties" in node:
        return [node]
    out: list[dict[str, Any]] = []
    for key in ("anyOf", "oneOf"):
        for sub in node.get(key, ()):
            out += _objects(schema, sub)
    if "items" in node:
        out += _objects(schema, node["items"])
    return out


def _lookup(schema: dict[str, Any], key: str) -> dict[str, Any]:
    """The property schema of a describe() key path such as
    reference[kind=step].start_m or disturbance.force[].sinusoid.amplitude."""
    parts = key.replace("[].", ".[]").replace("[kind=", ".[kind=").split(".")
    nodes = [schema]
    for part in parts[:-1]:
        if part.startswith("[kind="):
            kind = part[len("[kind="):-1]
            nodes = [o for o in nodes if o["properties"].get("kind", {}).get("const") == kind]
            continue
        if part.startswith("[]"):
            kind = part[2:]
            nodes = [o for o in nodes if o["properties"].get("kind", {}).get("const") == kind]
            continue
        nodes = [o for n in nodes for o in _objects(schema, n["properties"][part])]
        nodes = list({id(o): o for o in nodes}.values())  # a list or a single term: one def
    (node,) = nodes
    return node["properties"][parts[-1]]


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def test_every_documented_key_is_in_the_schema_with_its_default() -> None:
    schema = json_schema(Scenario, title="t")
    rows = describe(Scenario)
    assert len(rows) > 100
    for key, default, unit, _doc in rows:
        if unit.startswith("section"):
            continue
        prop = _lookup(schema, key)
        if "default" in prop:  # written as the reference table writes it
            assert _yaml_default(_tuples(prop["default"])) == default, key
        else:
            assert default in ("null", "{}"), key


SWEEP_HEAD = "scenario: paper_spiral\nsamples: 4\n"
BAD_SWEEPS = {
    "unknown sampling": SWEEP_HEAD + "sampling: halton\n",
    "unknown parameter kind": SWEEP_HEAD + "parameters: [{kind: beta, key: seed}]\n",
    "uniform without high": SWEEP_HEAD + "parameters: [{kind: uniform, key: plant.mass_scale, "
                                         "low: 1}]\n",
    "grid without values": SWEEP_HEAD + "parameters: [{kind: grid, key: plant.mass_scale}]\n",
    "unknown key": SWEEP_HEAD + "sample: 3\n",
    "no scenario": "samples: 4\n",
}


@pytest.mark.parametrize("case", list(BAD_SWEEPS))
def test_bad_sweeps_are_refused_by_loader_and_schema(case: str, tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(BAD_SWEEPS[case])
    with pytest.raises(ConfigError):
        load_sweep(f)
    v = jsonschema.Draft202012Validator(sweep_json_schema())
    assert not v.is_valid(yaml.safe_load(f.read_text()))


def test_every_wind_term_is_a_velocity_and_every_disturbance_term_an_acceleration() -> None:
    """The wind's terms (both sections) are in m/s, o1/o2's in m/s^2 or rad/s^2: the three
    term shapes are shared code, but not shared units (docs/design.md §13)."""
    rows = {key: unit for key, _, unit, _ in describe(Scenario)}
    for prefix in ("wind.terms[].", "plant.mujoco.wind.terms[]."):
        keys = [k for k in rows if k.startswith(prefix)
                and k.rsplit(".", 1)[1] in ("amplitude", "value")]
        assert len(keys) == 3, keys
        assert all(rows[k] == "m/s" for k in keys), {k: rows[k] for k in keys}
    for prefix in ("disturbance.force[].", "disturbance.torque[]."):
        keys = [k for k in rows if k.startswith(prefix)
                and k.rsplit(".", 1)[1] in ("amplitude", "value")]
        assert len(keys) == 3 and all("m/s^2" in rows[k] for k in keys), keys
