"""The per-physics-step inputs of a run of the MuJoCo plant (:mod:`.layout`'s table): the
disturbance o1, o2 (article Eq. 29) and the uniform wind at every step's time, evaluated once
a control period from Python, so the steps themselves need none."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.mujoco.stepping.layout import TAB_DIST, TAB_WIND

Array = NDArray[np.float64]

__all__ = ["RunTables", "TimeDisturbance", "DIST_AHEAD", "step_times", "takes_one_argument"]

#: disturbance(t (n,)) -> (o1 (n, 3), o2 (n, 3)): fwa_mj.disturbances.Disturbance's form
TimeDisturbance = Callable[[Array], tuple[Array, Array]]
#: control periods of disturbance evaluated in one call (:meth:`RunTables.disturbance`)
DIST_AHEAD = 100


class RunTables:
    """Fills a run's table rows from a time-only disturbance and a wind signal.

    disturbance: evaluated on the run's step times (or None); wind: a signal with ``at(t)``
    (n, 3) (or None); control_period_s, timestep_s: the plant's two rates.
    """

    def __init__(self, disturbance: TimeDisturbance | None, wind: Any,
                 control_period_s: float, timestep_s: float):
        self._dist = disturbance
        self._wind = wind
        self._ts, self._dt = control_period_s, timestep_s
        self._ahead: tuple[Array, Array, int] | None = None

    def fill(self, tab: Array, times: Array, *, held: bool) -> None:
        """tab[:n] for the steps at `times` (n,): the disturbance (none in a held run) and the
        wind signal's uniform wind; rows the sources leave are zero."""
        n = times.shape[0]
        rows = tab[:n]
        if self._dist is not None and not held:
            rows[:, TAB_DIST:TAB_DIST + 6] = self.disturbance(times)
        else:
            rows[:, TAB_DIST:TAB_DIST + 6] = 0.0
        if self._wind is not None:
            rows[:, TAB_WIND:TAB_WIND + 3] = self._wind.at(times)
        else:
            rows[:, TAB_WIND:TAB_WIND + 3] = 0.0

    def disturbance(self, times: Array) -> Array:
        """(n, 6) o1, o2 at the period's `times`.

        A disturbance that is elementwise in time (``elementwise_in_time``, as
        :class:`fwa_mj.disturbances.Disturbance`) is evaluated for the next :data:`DIST_AHEAD`
        periods in one call, each period's times built exactly as the plant builds them
        (:func:`step_times`), and sliced: the same operations on the same numbers, at a
        fraction of the per-call cost (some 45 us a period). A period whose times are not the
        table's rows bit for bit is evaluated on its own.
        """
        assert self._dist is not None
        n = times.shape[0]
        ahead = self._ahead
        if ahead is not None:
            tab_times, tab, ahead_n = ahead
            i = int(round((times[0] - tab_times[0]) / self._ts)) * n
            # rows built from the same start, count and step as `times` are `times`
            if 0 <= i <= tab_times.shape[0] - n and tab_times[i] == times[0] \
                    and ahead_n == n:
                return tab[i:i + n]
        ts, t0 = self._ts, float(times[0])
        k0 = int(round(t0 / ts))
        if not getattr(self._dist, "elementwise_in_time", False) or k0 * ts != t0:
            o1, o2 = self._dist(times)
            return np.hstack([np.asarray(o1, dtype=float), np.asarray(o2, dtype=float)])
        tab_times = np.concatenate([step_times((k0 + j) * ts, n, self._dt)
                                    for j in range(DIST_AHEAD)])
        o1, o2 = self._dist(tab_times)
        tab = np.hstack([np.asarray(o1, dtype=float), np.asarray(o2, dtype=float)])
        self._ahead = (tab_times, tab, n)
        return tab[0:n]


def step_times(t0: float, n: int, dt: float) -> Array:
    """(n,) the times of n physics steps of dt from t0: t0 + k dt, as the kernels compute
    them (:mod:`.evaluate`)."""
    times = np.arange(n, dtype=np.float64)
    times *= dt
    times += t0
    return times


def takes_one_argument(fn: Any) -> bool:
    """True for a callable of one (time-array) argument: the vectorised disturbance form."""
    try:
        params = [p for p in inspect.signature(fn).parameters.values()
                  if p.default is inspect.Parameter.empty
                  and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    except (TypeError, ValueError):
        return False
    return len(params) == 1
