"""The component registry: every plant and controller the rig can fly, by name.

A component is one folder and one registration (docs/design.md, "Components"): it declares its
settings (a frozen dataclass read by the scenario schema, whose fields become keys of the
``plant:`` or ``controller:`` section), its factory, its load-time checks, the telemetry it
records, the metrics it adds and the commands of ``fwa-mj`` it adds (a
:class:`fwa_mj.commands.Subcommand` each, e.g. the MuJoCo plant's ``trim``). The core
(runner, CLI, compare, sweep, manifest, metrics, recording) asks this module; it never tests
a ``kind`` string.

Built-in components register themselves when their package is imported; this module imports
them on first use (:func:`plants`, :func:`controllers`), so importing the registry is cheap and
free of cycles. Installed packages can add components through the entry-point groups
``fwa_mj.plants``, ``fwa_mj.controllers`` and ``fwa_mj.estimators`` (each entry point names a
zero-argument callable that registers, or a module whose import registers). A test or a script
registers its own with :func:`register_plant` / :func:`register_controller` /
:func:`register_estimator`::

    register_plant(PlantComponent(name="point_mass", doc="...", settings=PointMassSettings,
                                  build=lambda b: PointMass(b)))
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import threading
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # the registry is imported by config.py: no runtime import of the core here
    from fwa_mj.commands import Subcommand
    from fwa_mj.config import AircraftConfig, Scenario
    from fwa_mj.control.base import Controller, ControllerContext
    from fwa_mj.estimators.base import Estimator
    from fwa_mj.plants.base import Plant
    from fwa_mj.schema import Issue
    from fwa_mj.sim import RunResult

__all__ = ["Telemetry", "PlantBuild", "PlantComponent", "ControllerComponent", "Registry",
           "PLANTS", "CONTROLLERS", "register_plant", "register_controller", "plant_component",
           "controller_component", "plants", "controllers", "EstimatorComponent", "ESTIMATORS",
           "register_estimator", "estimator_component", "estimators", "commands"]

Window = NDArray[np.bool_]
#: metrics(result, window) -> entries merged into metrics.json (window: rows after
#: evaluation_start_s)
MetricsHook = Callable[["RunResult", Window], Mapping[str, Any]]
#: checks(scenario, scenario_dir) -> problems found at load time (bad input, never a crash)
ChecksHook = Callable[["Scenario", "Path | None"], "list[Issue]"]
#: resolve(scenario, scenario_dir) -> the scenario with relative paths made absolute etc.
ResolveHook = Callable[["Scenario", "Path | None"], "Scenario"]


@dataclass(frozen=True)
class Telemetry:
    """One declared telemetry channel: a value per control period, recorded by the runner.

    shape: of one period's value, () for a scalar; dtype: 'float' (filled with NaN where a
    period has none), 'int' (0) or 'bool' (False).
    """

    name: str
    shape: tuple[int, ...] = ()
    dtype: str = "float"
    unit: str = ""
    doc: str = ""

    def allocate(self, n: int) -> NDArray[Any]:
        fill: Any = {"float": np.nan, "int": 0, "bool": False}[self.dtype]
        dt: Any = {"float": np.float64, "int": np.int64, "bool": np.bool_}[self.dtype]
        return np.full((n, *self.shape), fill, dtype=dt)


@dataclass(frozen=True)
class PlantBuild:
    """What a plant factory gets.

    scenario: the resolved scenario. aircraft: the aircraft the plant must fly, i.e. the
    nominal one scaled by plant.mass_scale and plant.inertia_scale (model mismatch: the
    controller keeps the nominal). disturbance: the article's o1/o2 as a
    :class:`fwa_mj.disturbances.Disturbance` (None when zero).
    """

    scenario: Scenario
    aircraft: AircraftConfig
    disturbance: Any = None


@dataclass(frozen=True)
class PlantComponent:
    """A plant: its settings (fields inlined into ``plant:``), factory and hooks."""

    name: str
    doc: str
    settings: type
    build: Callable[[PlantBuild], Plant]
    checks: ChecksHook | None = None
    resolve: ResolveHook | None = None
    #: the files a run of this plant reads (hashed into the manifest)
    input_files: Callable[[Scenario], list[Path]] | None = None
    metrics: MetricsHook | None = None
    #: the Python code a scenario makes this plant import, for the user to see and allow
    #: (None: none; see fwa_mj/security.py)
    code: Callable[[Scenario], str | None] | None = None
    #: a module whose import pays the plant's one-off start-up costs (sweep workers warm up)
    warm_up: Callable[[], None] | None = None
    #: named variants `fwa-mj compare --variants` flies side by side, {label: dotted scenario
    #: overrides} (e.g. the MuJoCo plant's actuation modes); empty: the plant as configured
    variants: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: the commands of `fwa-mj` this plant adds (the MuJoCo plant's `trim`); a name a
    #: built-in command or another component's command has is refused at registration
    commands: tuple[Subcommand, ...] = ()


@dataclass(frozen=True)
class ControllerComponent:
    """A controller: its settings (fields inlined into ``controller:``), factory and hooks."""

    name: str
    doc: str
    settings: type
    build: Callable[[Scenario, ControllerContext], Controller]
    telemetry: tuple[Telemetry, ...] = ()
    checks: ChecksHook | None = None
    resolve: ResolveHook | None = None
    metrics: MetricsHook | None = None
    #: b0 of the position channels y'' = f + b0 U: the runner's true total disturbance
    #: f = a - b0 U_applied is what an extended state observer with this gain should see
    input_gain: Callable[[Scenario], float] = field(default=lambda sc: 1.0)
    #: the Python code a scenario makes this component import, for the user to see (None: none)
    code: Callable[[Scenario], str | None] | None = None
    #: the files a run of this controller reads (hashed into the manifest; none by default)
    input_files: Callable[[Scenario], list[Path]] | None = None
    warm_up: Callable[[], None] | None = None
    #: flown by `fwa-mj compare` when no --controllers are given (False for a controller that
    #: needs settings of the user's, such as `custom`)
    compare_by_default: bool = True
    #: the commands of `fwa-mj` this controller adds (as PlantComponent.commands)
    commands: tuple[Subcommand, ...] = ()


@dataclass(frozen=True)
class EstimatorComponent:
    """An estimator (docs/design.md §13): its settings (fields inlined into ``estimator:``),
    factory and hooks. It sits between the sensors and the controller: the controller flies
    on what it returns.

    build(scenario, context) -> an :class:`fwa_mj.estimators.base.Estimator`. metrics: entries
    merged into metrics.json (e.g. ``estimation``); an estimator without a hook adds nothing,
    so ``truth`` leaves every existing metric, and the set of keys, as it was.
    """

    name: str
    doc: str
    settings: type
    build: Callable[[Scenario, ControllerContext], Estimator]
    checks: ChecksHook | None = None
    metrics: MetricsHook | None = None


C = TypeVar("C", PlantComponent, ControllerComponent, EstimatorComponent)

_ENTRY_POINTS: Any = None
_ENTRY_POINTS_LOCK = threading.Lock()


def _entry_points(group: str) -> Any:
    """The installed entry points of `group`. Every installed distribution's metadata is
    read once a process (a read per slot was about 5 ms each, three slots loaded by every
    `fwa-mj run`), then each slot selects its group from it."""
    global _ENTRY_POINTS
    with _ENTRY_POINTS_LOCK:
        if _ENTRY_POINTS is None:
            _ENTRY_POINTS = importlib.metadata.entry_points()
        return _ENTRY_POINTS.select(group=group)


class Registry(Generic[C]):
    """Components of one slot ('plant' or 'controller'): the built-ins in their fixed order,
    then the others in registration order (whichever module happens to be imported first).

    builtins: (component name, module that registers it) pairs. check(slot, component):
    raises ValueError for a component this slot refuses, beyond the checks every slot makes.
    """

    def __init__(self, slot: str, builtins: tuple[tuple[str, str], ...], group: str, *,
                 check: Callable[[str, C], None] | None = None):
        self.slot = slot
        self._builtins = builtins
        self._group = group
        self._check: Callable[[str, C], None] | None = check
        self._items: dict[str, C] = {}
        self._loaded = False
        self._lock = threading.RLock()

    def _load(self) -> None:
        if self._loaded:
            return
        with self._lock:
            if self._loaded:
                return
            self._loaded = True  # set first: a built-in's import registers through add()
            for _, module in self._builtins:
                importlib.import_module(module)
            for ep in _entry_points(self._group):
                target = ep.load()
                if callable(target):
                    target()

    def add(self, component: C, *, replace: bool = False) -> C:
        """Register `component`; a second component of the same name is refused unless
        `replace` (tests re-register freely with replace=True)."""
        name = component.name
        if not name.isidentifier():
            raise ValueError(f"{self.slot} component name {name!r}: expected an identifier "
                             f"(letters, digits, underscores)")
        if not dataclasses.is_dataclass(component.settings):
            raise TypeError(f"{self.slot} {name!r}: settings must be a dataclass")
        with self._lock:
            self._load()
            if name in self._items and not replace:
                raise ValueError(f"a {self.slot} named {name!r} is registered already")
            mine = {f.name for f in dataclasses.fields(component.settings)}
            for other in self._items.values():
                if other.name == name:
                    continue
                clash = mine & {f.name for f in dataclasses.fields(other.settings)}
                if clash:
                    raise ValueError(f"{self.slot} {name!r}: settings keys {sorted(clash)} are "
                                     f"taken by the {self.slot} {other.name!r}")
            if self._check is not None:
                self._check(self.slot, component)
            self._items[name] = component
        return component

    def remove(self, name: str) -> None:
        with self._lock:
            self._items.pop(name, None)

    def get(self, name: str) -> C:
        self._load()
        try:
            return self._items[name]
        except KeyError:
            raise KeyError(f"no {self.slot} named {name!r}; registered: "
                           f"{', '.join(self.names())}") from None

    def names(self) -> tuple[str, ...]:
        self._load()
        first = [name for name, _ in self._builtins if name in self._items]
        return tuple(first + [name for name in self._items if name not in first])

    def __iter__(self) -> Iterator[C]:
        return iter([self._items[name] for name in self.names()])

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._items


def _check_commands(slot: str, component: PlantComponent | ControllerComponent) -> None:
    """A component's commands need names of their own: none a built-in command's, none twice,
    none another registered component's (whichever of two registers second is refused)."""
    from fwa_mj.commands import command_name_problem

    owners: list[tuple[str, PlantComponent | ControllerComponent]] = [
        ("plant", c) for c in PLANTS._items.values()]  # registered so far: nothing loaded
    owners += [("controller", c) for c in CONTROLLERS._items.values()]
    seen: set[str] = set()
    for command in component.commands:
        problem = command_name_problem(command.name)
        if problem is not None:
            raise ValueError(f"{slot} {component.name!r}: {problem}")
        if command.name in seen:
            raise ValueError(f"{slot} {component.name!r}: command {command.name!r} declared "
                             f"twice")
        seen.add(command.name)
        for other_slot, other in owners:
            if (other_slot, other.name) != (slot, component.name) and \
                    command.name in {c.name for c in other.commands}:
                raise ValueError(f"{slot} {component.name!r}: command {command.name!r} is "
                                 f"declared by the {other_slot} {other.name!r} already")


PLANTS: Registry[PlantComponent] = Registry(
    "plant", (("reduced", "fwa_mj.plants.reduced"), ("mujoco", "fwa_mj.plants.mujoco")),
    "fwa_mj.plants", check=_check_commands)
CONTROLLERS: Registry[ControllerComponent] = Registry(
    "controller", (("ladrc_mpc", "fwa_mj.control.ladrc_mpc"), ("pid", "fwa_mj.control.pid"),
                   ("custom", "fwa_mj.control.custom")), "fwa_mj.controllers",
    check=_check_commands)


ESTIMATORS: Registry[EstimatorComponent] = Registry(
    "estimator", (("truth", "fwa_mj.estimators.truth"),
                  ("complementary", "fwa_mj.estimators.complementary"),
                  ("kf", "fwa_mj.estimators.kf")), "fwa_mj.estimators")


def register_plant(component: PlantComponent, *, replace: bool = False) -> PlantComponent:
    """Make `component` flyable as ``plant.kind: <component.name>``."""
    return PLANTS.add(component, replace=replace)


def register_controller(component: ControllerComponent, *,
                        replace: bool = False) -> ControllerComponent:
    """Make `component` flyable as ``controller.kind: <component.name>``."""
    return CONTROLLERS.add(component, replace=replace)


def register_estimator(component: EstimatorComponent, *,
                       replace: bool = False) -> EstimatorComponent:
    """Make `component` usable as ``estimator.kind: <component.name>``."""
    return ESTIMATORS.add(component, replace=replace)


def plant_component(sc: Scenario) -> PlantComponent:
    """The component of the scenario's plant."""
    return PLANTS.get(sc.plant.kind)


def controller_component(sc: Scenario) -> ControllerComponent:
    """The component of the scenario's controller."""
    return CONTROLLERS.get(sc.controller.kind)


def estimator_component(sc: Scenario) -> EstimatorComponent:
    """The component of the scenario's estimator."""
    return ESTIMATORS.get(sc.estimator.kind)


def plants() -> tuple[str, ...]:
    """Names of the registered plants."""
    return PLANTS.names()


def controllers() -> tuple[str, ...]:
    """Names of the registered controllers."""
    return CONTROLLERS.names()


def estimators() -> tuple[str, ...]:
    """Names of the registered estimators."""
    return ESTIMATORS.names()


def commands() -> tuple[Subcommand, ...]:
    """The commands the registered plants, then controllers, add to `fwa-mj`."""
    return tuple(command for slot in (PLANTS, CONTROLLERS) for component in slot
                 for command in component.commands)
