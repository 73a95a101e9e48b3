"""The assignment kernel (service/core/assignment.py) picks the pairs scipy's
``linear_sum_assignment`` picks, ties and gated-out pairs included (the tracker's association
must not change with it)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from service.core.assignment import assign


def test_the_same_pairs_as_scipy_on_random_wide_tall_tied_and_gated_matrices() -> None:
    rng = np.random.default_rng(0)
    for trial in range(3000):
        rows, cols = rng.integers(0, 7, 2)
        cost = rng.uniform(0.0, 1.0, (rows, cols))
        if trial % 3 == 0:
            cost = np.round(cost * 3.0) / 3.0  # many ties
        cost = np.where(rng.uniform(size=(rows, cols)) < 0.4, 1e9, cost)  # gated out
        if trial % 7 == 0:
            cost[:] = 1e9
        want, got = linear_sum_assignment(cost), assign(cost)
        np.testing.assert_array_equal(got[0], want[0], err_msg=f"rows, trial {trial}")
        np.testing.assert_array_equal(got[1], want[1], err_msg=f"cols, trial {trial}")


def test_a_tall_matrix_is_assigned_by_row() -> None:
    cost = np.array([[5.0, 1.0], [1.0, 5.0], [0.5, 3.0]])
    rows, cols = assign(cost)
    assert rows.tolist() == [0, 2] and cols.tolist() == [1, 0]
    want = linear_sum_assignment(cost)
    assert rows.tolist() == want[0].tolist() and cols.tolist() == want[1].tolist()
