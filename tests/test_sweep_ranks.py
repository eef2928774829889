"""The sweep summary's ranks (fwa_mj.sweep.summary._ranks) against scipy's rankdata, the
reference it replaced (docs/performance.md, "Sweeps": scipy.stats is no longer imported at
the end of every sweep)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import rankdata

from fwa_mj.sweep.summary import _ranks


@pytest.mark.parametrize("seed", range(20))
def test_ranks_are_scipys_average_ranks_with_and_without_ties(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    # few distinct values: many ties; and continuous values: none
    for x in (rng.integers(0, 5, n).astype(float), rng.standard_normal(n),
              np.round(rng.standard_normal(n), 1)):
        np.testing.assert_array_equal(_ranks(x), np.asarray(rankdata(x), float))


def test_ranks_of_edge_cases() -> None:
    for x in ([], [3.0], [2.0, 2.0, 2.0], [np.inf, -np.inf, 0.0, np.inf], [-0.0, 0.0, 1.0]):
        a = np.array(x, float)
        np.testing.assert_array_equal(_ranks(a), np.asarray(rankdata(a), float))
    nan = _ranks(np.array([1.0, np.nan, 2.0]))
    assert nan.shape == (3,) and np.isnan(nan).all()
    assert np.isnan(np.asarray(rankdata([1.0, np.nan, 2.0]), float)).all()
