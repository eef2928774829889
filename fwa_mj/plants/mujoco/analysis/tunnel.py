"""The virtual wind tunnel of the flapping actuation (docs/aero_database.md, "How it is built"):
the MuJoCo plant held at the origin in a steady airflow
(:meth:`fwa_mj.plants.mujoco.plant.MujocoPlant.hold_run` on a plant without an allocator)
builds the cycle-averaged wrench map (:class:`fwa_mj.plants.flapping.wrench_map.WrenchMap`)
from the plant's own aerodynamic kernel, and the allocator of a flapping-mode scenario is made
from it (:func:`allocator_for`).

The body is held level; angle of attack and sideslip are the airflow's direction,
``wind_W = -V (cos a cos b, sin b, -sin a cos b)``. A wing point is one held run: both wings
flap at (f, A) in that airflow, one beat settles the servos, the next is averaged
(zero-order hold, as MuJoCo receives it). Because the right wing at sideslip beta is the left
wing's mirror at -beta, one run at beta >= 0 fills the left wing's table at +beta and -beta;
at zero airspeed there is one run per (f, A). Tail and fuselage have no wingbeat: each
deflection is read after a few steps. The rate derivatives are a rotary balance (the held
body turning at +-RATE_STEP_RADPS about each axis, central differences) over airspeed,
frequency and amplitude.

The points are independent (each starts from a reset plant), so the build runs in parallel
worker processes (:func:`build_wrench_map`; the same numbers in any order, tested) and shows
its progress with the time left on a terminal. Built at load and cached on disk (``.npz``,
:mod:`fwa_mj.plants.flapping.cache`) under a key that hashes everything it depends on: the
model file's bytes, the aircraft, the aerodynamic settings, the wing schedule, the drive and
tail settings, the timestep and integrator and the grids. ``allocation.coefficients`` builds
the map with another wing coefficient set than the plant flies (allocation model mismatch).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj import interrupts
from fwa_mj.cache_trust import record_artefact, verify_artefact
from fwa_mj.plants.flapping.allocator import Allocator, WeightedLeastSquares
from fwa_mj.plants.flapping.cache import cache_dir
from fwa_mj.plants.flapping.wrench_map import MAP_VERSION, MIRROR, MapGrids, WrenchMap
from fwa_mj.waits import Wait

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.mujoco.plant import MujocoPlant

Array = NDArray[np.float64]

__all__ = ["build_wrench_map", "load_or_build", "allocator_for", "map_key", "map_grids",
           "element_wrench", "WindTunnel", "Beat", "airflow", "RATE_STEP_RADPS"]

#: the body rate of the rotary balance the rate derivatives are measured with (+- about
#: each body axis), rad/s: about the rates of the shipped turn (yaw 0.5 rad/s)
RATE_STEP_RADPS = 0.5
#: steps a tail deflection is held before its wrench is read (no wingbeat: steady)
TAIL_STEPS = 4
_MIRROR8 = np.concatenate([MIRROR, [1.0, 1.0]])


def airflow(V: float, alpha: float, beta: float = 0.0) -> Array:
    """(3,) the wind on a body held level at air data (V, alpha, beta): the body's velocity
    relative to the air, ``V (cos a cos b, sin b, -sin a cos b)``, reversed."""
    return -V * np.array([math.cos(alpha) * math.cos(beta), math.sin(beta),
                          -math.sin(alpha) * math.cos(beta)])


def _tunnel_scenario(sc: Scenario) -> Scenario:
    """The scenario the map is built on: the MuJoCo plant in flapping mode, no disturbance,
    no wind, held at the origin level; the map's coefficient set when one is given."""
    from fwa_mj.config import DisturbanceConfig, InitialConfig

    mj = sc.plant.mujoco
    coef = mj.allocation.coefficients or mj.aero.coefficients
    mj = dataclasses.replace(mj, actuation="flapping",
                             aero=dataclasses.replace(mj.aero, coefficients=coef),
                             wind=dataclasses.replace(mj.wind, terms=()))
    plant = sc.plant.with_settings("mujoco", mujoco=mj)
    plant = dataclasses.replace(plant, kind="mujoco")
    return dataclasses.replace(sc, plant=plant, disturbance=DisturbanceConfig(),
                               initial=InitialConfig())


def map_grids(sc: Scenario) -> MapGrids:
    """The map's grids from ``plant.mujoco.allocation`` and the drive's and tail's ranges."""
    mj = sc.plant.mujoco
    a, d, t = mj.allocation, mj.flapping_drive, mj.tail
    f_lo, f_hi = (float(v) for v in d.frequency_range_hz)
    a_lo, a_hi = (math.radians(float(v)) for v in d.amplitude_range_deg)
    al_lo, al_hi = (math.radians(float(v)) for v in a.alpha_range_deg)
    b = math.radians(a.sideslip_max_deg)
    r = math.radians(t.range_deg)
    return MapGrids(
        airspeeds=_nodes(0.0, a.max_airspeed_mps, a.airspeed_points),
        alphas=_nodes(al_lo, al_hi, a.alpha_points),
        sideslips=_nodes(-b, b, a.sideslip_points),
        frequencies=_nodes(f_lo, f_hi, a.frequency_points),
        amplitudes=_nodes(a_lo, a_hi, a.amplitude_points),
        deflections=_nodes(-r, r, a.deflection_points),
        rate_frequencies=_nodes(f_lo, f_hi, a.rate_frequency_points),
        rate_amplitudes=_nodes(a_lo, a_hi, a.rate_amplitude_points))


def _nodes(lo: float, hi: float, n: int) -> Array:
    """n uniform nodes from lo to hi; one node: the middle."""
    return np.linspace(lo, hi, n) if n > 1 else np.array([0.5 * (lo + hi)])


def map_key(sc: Scenario) -> str:
    """sha256 of everything the map of `sc` depends on (module doc)."""
    from fwa_mj.config import resolved_aircraft
    from fwa_mj.plants.mujoco.config import physics_step, stage_coupled
    from fwa_mj.plants.mujoco.model.files import model_file

    t = _tunnel_scenario(sc)
    mj = t.plant.mujoco
    parts: dict[str, Any] = {
        "version": MAP_VERSION,
        "model_sha256": hashlib.sha256(model_file(mj.model).read_bytes()).hexdigest(),
        "aircraft": dataclasses.asdict(resolved_aircraft(t)),
        "aero": dataclasses.asdict(mj.aero), "flapping": dataclasses.asdict(mj.flapping),
        "drive": dataclasses.asdict(mj.flapping_drive), "tail": dataclasses.asdict(mj.tail),
        "grid": {k: v for k, v in dataclasses.asdict(mj.allocation).items()
                 if k not in _NOT_IN_KEY},
        "timestep_s": physics_step(mj), "integrator": mj.integrator,
        "coupling": "stage" if stage_coupled(mj) else "step",
        "control_period_s": t.control_period_s,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


#: allocation settings that say how the map is used or built, not what it holds
_NOT_IN_KEY = ("cache_dir", "body_rates", "build_workers", "regularisation_null")


def _wing_masks(names: tuple[str, ...]) -> dict[str, NDArray[np.bool_]]:
    arr = np.array(names)
    return {"wing_left": np.char.startswith(arr, "wing_left"),
            "wing_right": np.char.startswith(arr, "wing_right"),
            "elevator": arr == "tail_horizontal", "rudder": arr == "tail_vertical",
            "fuselage": arr == "fuselage"}


def element_wrench(rec: Array, mask: NDArray[np.bool_]) -> Array:
    """(n, 6) force and moment about the origin (the held com) of the masked elements of a
    :meth:`hold_run` element record rec (n, ne, 6: force, point)."""
    F = rec[:, mask, 0:3]
    r = rec[:, mask, 3:6]
    return np.concatenate([F.sum(axis=1), np.cross(r, F).sum(axis=1)], axis=1)


@dataclass(frozen=True)
class Beat:
    """One held beat (:meth:`WindTunnel.beat`): each (6,) beat-mean wrench (body = world,
    about the com, N and N m) of the whole aircraft and of each part; the mean power of each
    wing's two servos, W; the share of the beat each flap hinge spent at the drive's torque
    limit."""

    whole: Array
    parts: dict[str, Array]
    power_W: tuple[float, float]
    torque_limited: tuple[float, float]

    @property
    def wings(self) -> Array:
        return self.parts["wing_left"] + self.parts["wing_right"]


class WindTunnel:
    """The wind-tunnel plant of the map (module doc), for held-body beats at any settings,
    airflow and body rate."""

    def __init__(self, sc: Scenario):
        from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
        from fwa_mj.plants.mujoco.plant import MujocoPlant

        self.plant: MujocoPlant = MujocoPlant(_tunnel_scenario(sc), wind_tunnel=True)
        act = self.plant.actuation
        assert isinstance(act, FlappingActuation)
        self.act = act
        self.masks = _wing_masks(self.plant.elements.names)
        self.every = np.ones(self.plant.elements.count, dtype=bool)

    def _rest(self, u: Array) -> None:
        from fwa_mj.plants.base import PlantState

        self.plant.reset(PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                                    np.zeros(3)))
        self.act.set_settings(np.asarray(u, dtype=float), immediate=True)

    def beat_steps(self, f: float) -> tuple[int, int]:
        """(settling steps k0, total steps n) of a held beat at frequency f."""
        dt = self.plant.timestep_s
        beat = 1.0 / f
        return int(math.floor(beat / dt)), int(math.ceil(2.0 * beat / dt)) + 1

    def beat(self, u: Array, wind_W: Array, omega_B: Array | None = None) -> Beat:
        """The second beat of a held run at settings u (5,) in the uniform wind wind_W (m/s),
        the body turning at omega_B (rad/s) or at rest."""
        from fwa_mj.plants.mujoco.analysis.trim import zoh_mean

        p, act = self.plant, self.act
        dt = p.timestep_s
        beat = 1.0 / float(u[0])
        k0, n = self.beat_steps(float(u[0]))
        rec = np.zeros((n - k0, p.elements.count, 6))
        self._rest(u)
        p.hold_run(k0, wind_W=wind_W, omega_B=omega_B)
        act.clear_work()
        limited0 = act.torque_limited_steps()
        p.hold_run(n - k0, wind_W=wind_W, elements=rec, omega_B=omega_B)
        limited = (act.torque_limited_steps() - limited0) / (n - k0)
        t0, t1 = beat - k0 * dt, 2.0 * beat - k0 * dt
        parts = {name: zoh_mean(element_wrench(rec, m), dt, t0, t1)
                 for name, m in self.masks.items()}
        work = act.work()
        T = (n - k0) * dt
        return Beat(zoh_mean(element_wrench(rec, self.every), dt, t0, t1), parts,
                    (float(work[[0, 2]].sum() / T), float(work[[1, 3]].sum() / T)),
                    (float(limited[0]), float(limited[1])))

    def steady(self, u: Array, wind_W: Array, steps: int = TAIL_STEPS) -> dict[str, Array]:
        """Each part's (6,) wrench after `steps` held steps at settings u: the tail's and
        fuselage's steady wrench (no wingbeat to average)."""
        rec = np.zeros((steps, self.plant.elements.count, 6))
        self._rest(u)
        self.plant.hold_run(steps, wind_W=wind_W, elements=rec)
        return {name: element_wrench(rec, m)[-1] for name, m in self.masks.items()}


# ---- the build: independent tasks, run in this process or in worker processes


@dataclass(frozen=True)
class _Task:
    """One unit of the build: kind 'wing' (V, alpha, beta >= 0, f, A), 'rate' (V, f, A) or
    'tail' (V, alpha, beta: every deflection); index: where its answer goes; steps: the
    physics steps it costs (the progress line's measure of work)."""

    kind: str
    index: tuple[int, ...]
    values: tuple[float, ...]
    steps: int


def _tasks(grids: MapGrids, tunnel_dt: float, u0_tail: Array) -> list[_Task]:
    g = grids
    nb = g.sideslips.size
    half = [j for j in range(nb) if g.sideslips[j] >= -1e-12]  # beta >= 0 (mirror for < 0)
    out: list[_Task] = []

    def beat_steps(f: float) -> int:
        return int(math.ceil(2.0 / f / tunnel_dt)) + 1

    for i, V in enumerate(g.airspeeds):
        combos = [(0, half[0])] if V == 0.0 else [(a, b) for a in range(g.alphas.size)
                                                   for b in half]
        for a, b in combos:
            for j, f in enumerate(g.frequencies):
                for k, A in enumerate(g.amplitudes):
                    out.append(_Task("wing", (i, a, b, j, k),
                                     (float(V), float(g.alphas[a]), float(g.sideslips[b]),
                                      float(f), float(A)), beat_steps(float(f))))
        for j, f in enumerate(g.rate_frequencies):
            for k, A in enumerate(g.rate_amplitudes):
                out.append(_Task("rate", (i, j, k), (float(V), float(f), float(A)),
                                 6 * beat_steps(float(f))))
        for a, b in combos:
            out.append(_Task("tail", (i, a, b), (float(V), float(g.alphas[a]),
                                                 float(g.sideslips[b])),
                             TAIL_STEPS * g.deflections.size))
    return out


_WORKER: dict[str, Any] = {}


def _worker_init(sc: Scenario | None, deflections: Array) -> None:
    """A worker process: Ctrl-C is the parent's to answer (it ends the workers); the tunnel
    is inherited (fork) or built once here (spawn). A failure is kept for the first task to
    raise (a worker that died in its initializer would only be replaced, again and again)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER["deflections"] = deflections
    if sc is not None:
        try:
            _WORKER["tunnel"] = WindTunnel(sc)
        except BaseException as exc:  # noqa: B036 - reported by the task, never lost
            _WORKER["error"] = exc


def _run_task(tun: WindTunnel, task: _Task, deflections: Array) -> Array:
    """The answer of one task: 'wing' (2, 8): the left wing at +beta and the right wing
    mirrored (the left wing at -beta), each [wrench, power, torque share]; 'rate' (6, 3);
    'tail' (2 nd + 1, 6): elevator rows, rudder rows, fuselage."""
    u0 = tun.act.nominal()
    if task.kind == "wing":
        V, a, b, f, A = task.values
        beat = tun.beat(np.array([f, A, A, 0.0, 0.0]), airflow(V, a, b))
        left = np.concatenate([beat.parts["wing_left"],
                               [beat.power_W[0], beat.torque_limited[0]]])
        right = np.concatenate([beat.parts["wing_right"],
                                [beat.power_W[1], beat.torque_limited[1]]])
        return np.stack([left, _MIRROR8 * right])
    if task.kind == "rate":
        V, f, A = task.values
        u = np.array([f, A, A, 0.0, 0.0])
        D = np.zeros((6, 3))
        for axis in range(3):
            omega = np.zeros(3)
            omega[axis] = RATE_STEP_RADPS
            up = tun.beat(u, airflow(V, 0.0), omega).whole
            down = tun.beat(u, airflow(V, 0.0), -omega).whole
            D[:, axis] = (up - down) / (2.0 * RATE_STEP_RADPS)
        return D
    V, a, b = task.values
    nd = deflections.size
    rows = np.zeros((2 * nd + 1, 6))
    for j, d in enumerate(deflections):
        parts = tun.steady(np.array([u0[0], u0[1], u0[2], d, d]), airflow(V, a, b))
        rows[j], rows[nd + j], rows[-1] = parts["elevator"], parts["rudder"], parts["fuselage"]
    return rows


def _run_chunk(chunk: tuple[int, list[_Task]]) -> tuple[int, list[Array]]:
    if "error" in _WORKER:
        raise _WORKER["error"]
    tun = _WORKER["tunnel"]
    return chunk[0], [_run_task(tun, t, _WORKER["deflections"]) for t in chunk[1]]


def _start_method() -> str:
    """'fork' from this process on Linux while it runs one Python thread and has not loaded
    the recording stack (the children then inherit the built tunnel and the compiled
    kernels; the sweep's rule, docs/design.md "Outputs"), else 'spawn'."""
    if (sys.platform.startswith("linux") and threading.active_count() == 1
            and "rerun" not in sys.modules
            and "fork" in multiprocessing.get_all_start_methods()):
        return "fork"
    return "spawn"


def build_workers(sc: Scenario) -> int:
    """Worker processes of the build: ``allocation.build_workers``, else the CPUs this
    process may run on."""
    n = sc.plant.mujoco.allocation.build_workers
    if n is not None:
        return int(n)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _chunks(tasks: list[_Task], n_chunks: int) -> list[list[_Task]]:
    """Tasks dealt into chunks of about equal cost, the costliest first (load balance)."""
    order = sorted(tasks, key=lambda t: -t.steps)
    total = sum(t.steps for t in tasks)
    target = max(1, total // max(1, n_chunks))
    out: list[list[_Task]] = []
    cur: list[_Task] = []
    acc = 0
    for t in order:
        cur.append(t)
        acc += t.steps
        if acc >= target:
            out.append(cur)
            cur, acc = [], 0
    if cur:
        out.append(cur)
    return out


def build_wrench_map(sc: Scenario, *, workers: int | None = None,
                     grids: MapGrids | None = None) -> WrenchMap:
    """Build the map of `sc` in the virtual wind tunnel (no cache; see :func:`load_or_build`),
    in `workers` processes (default :func:`build_workers`; 1: in this process), a
    :class:`fwa_mj.waits.Wait` counted in the tunnel's physics steps (the command line says
    what it is and, on a terminal, the time left). A signal
    (Ctrl-C, SIGTERM) ends the build and its workers within a fraction of a second
    (KeyboardInterrupt). grids: other grids than the scenario's (its key then says nothing
    of them: such a map is never cached by :func:`load_or_build`)."""
    from fwa_mj.config import resolved_aircraft

    t0 = time.perf_counter()
    t = _tunnel_scenario(sc)
    grids = map_grids(t) if grids is None else grids
    n_workers = build_workers(sc) if workers is None else max(1, int(workers))
    tunnel = WindTunnel(sc)
    tasks = _tasks(grids, tunnel.plant.timestep_s, tunnel.act.nominal())
    beats = sum(1 for x in tasks if x.kind == "wing") + 6 * sum(1 for x in tasks
                                                                if x.kind == "rate")
    what = (f"building the flapping wrench map (once per aircraft; {beats} held beats, "
            f"{n_workers} process{'es' if n_workers > 1 else ''})")
    with Wait(what, sum(x.steps for x in tasks), "tunnel steps") as bar:
        results = _fly_tasks(sc, tunnel, tasks, grids, n_workers, bar)
    wmap = _assemble(grids, tasks, results, resolved_aircraft(t), map_key(sc),
                     time.perf_counter() - t0)
    return wmap


def _fly_tasks(sc: Scenario, tunnel: WindTunnel, tasks: list[_Task], grids: MapGrids,
               n_workers: int, bar: Wait) -> dict[int, Array]:
    """Each task's table rows, flown here or in `n_workers` processes; `bar` advanced by each
    task's physics steps."""
    results: dict[int, Array] = {}
    index = {id(x): i for i, x in enumerate(tasks)}
    if n_workers == 1:
        for i, x in enumerate(tasks):
            if interrupts.received():
                raise KeyboardInterrupt
            results[i] = _run_task(tunnel, x, grids.deflections)
            bar.advance(x.steps)
    else:
        chunks = _chunks(tasks, 24 * n_workers)
        method = _start_method()
        if method == "fork":
            _WORKER["tunnel"] = tunnel  # inherited by the children
        pool = multiprocessing.get_context(method).Pool(
            n_workers, initializer=_worker_init,
            initargs=(None if method == "fork" else sc, grids.deflections))
        try:
            answers = pool.imap_unordered(_run_chunk, list(enumerate(chunks)))
            for _ in chunks:
                while True:  # wake up for a signal while the workers fly
                    if interrupts.received():
                        raise KeyboardInterrupt
                    try:
                        c, rows = answers.next(timeout=0.2)
                        break
                    except multiprocessing.TimeoutError:
                        continue
                for x, r in zip(chunks[c], rows, strict=True):
                    results[index[id(x)]] = r
                bar.advance(sum(x.steps for x in chunks[c]))
        except BaseException:
            pool.terminate()
            raise
        finally:
            _WORKER.pop("tunnel", None)
        pool.close()
        pool.join()
    return results


def _assemble(grids: MapGrids, tasks: list[_Task], results: dict[int, Array], aircraft: Any,
              key: str, build_s: float) -> WrenchMap:
    g = grids
    nV, na, nb, nf, nA = g.shape()
    nd = g.deflections.size
    wing = np.full((nV, na, nb, nf, nA, 8), np.nan)
    elev = np.full((nV, na, nb, nd, 6), np.nan)
    rud = np.full((nV, na, nb, nd, 6), np.nan)
    fus = np.full((nV, na, nb, 6), np.nan)
    rates = np.full((nV, g.rate_frequencies.size, g.rate_amplitudes.size, 6, 3), np.nan)
    mirror = {b: int(np.argmin(np.abs(g.sideslips + g.sideslips[b]))) for b in range(nb)}
    for i, x in enumerate(tasks):
        r = results[i]
        if x.kind == "rate":
            rates[x.index] = r
            continue
        iv, a, b = x.index[:3]
        # zero airspeed: the airflow has no direction, one run stands for every alpha, beta
        targets = ([(aa, bb) for aa in range(na) for bb in range(nb)] if g.airspeeds[iv] == 0
                   else [(a, b), (a, mirror[b])])
        for aa, bb in targets:
            if x.kind == "wing":
                j, k = x.index[3:]
                # the left wing at +beta, the mirrored right wing at -beta (at beta = 0 both:
                # the left wing's own run, the symmetry is tested)
                row = r[0] if (bb == b or g.airspeeds[iv] == 0) else r[1]
                wing[iv, aa, bb, j, k] = row
            elif bb == b or g.airspeeds[iv] == 0:  # the tail's and fuselage's own run
                elev[iv, aa, bb] = r[:nd]
                rud[iv, aa, bb] = r[nd:2 * nd]
                fus[iv, aa, bb] = r[-1]
            else:
                # at -beta their mirror image: the elevator's at the same deflection, the
                # rudder's at the opposite one (the deflection grid is symmetric)
                elev[iv, aa, bb] = MIRROR * r[:nd]
                rud[iv, aa, bb] = MIRROR * r[nd:2 * nd][::-1]
                fus[iv, aa, bb] = MIRROR * r[-1]
    return WrenchMap(g, wing, elev, rud, fus, rates, float(aircraft.mass_kg),
                     float(aircraft.gravity_mps2), key, build_s)


def load_or_build(sc: Scenario, *, use_cache: bool = True) -> WrenchMap:
    """The map of `sc` from the cache (keyed by :func:`map_key`), else built and cached."""
    key = map_key(sc)
    path = cache_dir(sc.plant.mujoco.allocation.cache_dir) / f"{key[:32]}.npz"
    if use_cache and verify_artefact(path):  # a map damaged since it was saved is rebuilt
        cached = WrenchMap.load(path)
        if cached is not None and cached.key == key:
            return cached
    wmap = build_wrench_map(sc)
    bad = [name for name in ("wing_left", "elevator", "rudder", "fuselage", "rates")
           if not np.all(np.isfinite(getattr(wmap, name)))]
    if bad:  # never cached, never handed to the allocator (whose solve would raise)
        raise _unstable_tunnel(sc, bad)
    try:
        wmap.save(path)
        record_artefact(path)
    except OSError:
        pass  # a read-only cache folder costs a rebuild next time, never the run
    return wmap


def _unstable_tunnel(sc: Scenario, tables: list[str]) -> Exception:
    """The bad-input error of a wind tunnel that went unstable (a physics step too coarse)."""
    from fwa_mj.plants.mujoco.config import physics_step
    from fwa_mj.schema import ConfigError, Issue

    mj = sc.plant.mujoco
    return ConfigError(sc.name, [Issue("plant.mujoco.timestep_s", (
        f"the wrench map's virtual wind tunnel went unstable at a {physics_step(mj) * 1e3:g} ms "
        f"{mj.integrator} step (non-finite {', '.join(tables)}); fly a smaller physics step "
        f"(docs/timestep_study.md)"))])


def allocator_for(sc: Scenario) -> Allocator:
    """The allocator of a flapping-mode scenario: its map (cached) and its settings' bounds."""
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation

    wmap = load_or_build(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    return WeightedLeastSquares(wmap, lo, hi,
                                null_weight=sc.plant.mujoco.allocation.regularisation_null)

