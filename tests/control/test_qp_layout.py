"""The QP layout against a constraint matrix written out by hand from its definition."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from espp_traffic.control import QPLayout


@pytest.mark.parametrize(("n_p", "n_c"), [(3, 2), (5, 5), (4, 1)])
def test_constraint_matrix_is_the_stacked_blocks(n_p: int, n_c: int) -> None:
    rng = np.random.default_rng(n_p * 10 + n_c)
    steps = rng.normal(size=(n_p + 1, 4))
    steps[0] = 0.0  # S_0 = 0
    lay = QPLayout(n_p, n_c)
    source = np.concatenate((steps.ravel(), [1.0, -1.0]))
    a = sp.csc_matrix(
        (source[lay.a_src], lay.a_rows, lay.a_indptr), shape=(lay.n_rows, lay.n_var)
    ).toarray()

    expected = np.zeros((2 * n_c + 1 + 8 * n_p, n_c + 1))
    expected[:n_c, :n_c] = np.eye(n_c)  # (30c)
    expected[n_c : 2 * n_c, :n_c] = np.tril(np.ones((n_c, n_c)))  # u_k = u_prev + sum du
    expected[2 * n_c, n_c] = 1.0  # eps >= 0
    for k in range(1, n_p + 1):
        for ch in range(4):
            lo_row = 2 * n_c + 1 + 4 * (k - 1) + ch
            hi_row = lo_row + 4 * n_p
            for i in range(min(k, n_c)):  # x_k = f_k + sum_{i<k} S_{k-i} du_i
                expected[lo_row, i] = expected[hi_row, i] = steps[k - i, ch]
            if ch == 0:  # only Y is softened by the slack
                expected[lo_row, n_c], expected[hi_row, n_c] = 1.0, -1.0
    np.testing.assert_array_equal(a, expected)
    assert lay.n_rows == expected.shape[0] and lay.n_var == n_c + 1


def test_cost_pattern_is_the_upper_triangle_and_the_slack() -> None:
    lay = QPLayout(6, 3)
    mask = np.zeros((4, 4), dtype=bool)
    mask[lay.p_rows, lay.p_cols] = True
    expected = np.zeros((4, 4), dtype=bool)
    expected[:3, :3] = np.triu(np.ones((3, 3), dtype=bool))
    expected[3, 3] = True
    np.testing.assert_array_equal(mask, expected)
    np.testing.assert_array_equal(lay.p_indptr, [0, 1, 3, 6, 7])
