r"""Layout of the lateral MPC's QP: variables, row blocks and the CSC sparsity patterns.

Decision variables :math:`z = [\Delta u_0, \dots, \Delta u_{N_c-1}, \epsilon]`
(``n_var = N_c + 1``; column ``N_c`` is the slack). The constraint matrix
:math:`A` (``l <= A z <= u``) is stacked in five row blocks; the output rows
are in (step, state) order, ``row = block start + 4 (k - 1) + channel`` for
prediction step :math:`k = 1..N_p` and channel ``Y, beta, psi, psi_dot``
(:class:`~espp_traffic.control.lateral_model.LateralState`):

================  =========  =======================  =================  =======================
block             rows       columns of ``du``        column of ``eps``  bounds ``l .. u``
================  =========  =======================  =================  =======================
``du`` (30c)      ``N_c``    identity                 --                 ``+-du_max``
``u`` (30d, 30e)  ``N_c``    lower triangle of ones   --                 ``+-u_max - u_prev``
``eps``           1          --                       1                  ``[0, inf)``
``out_lo`` (30f)  ``4 N_p``  ``Theta`` (causal part)  1 on ``Y`` rows    ``lo_k - f_k .. inf``
``out_hi`` (30f)  ``4 N_p``  ``Theta`` (causal part)  -1 on ``Y`` rows   ``-inf .. hi_k - f_k``
================  =========  =======================  =================  =======================

:math:`\Theta_{k,i} = S_{k-i}` (the step response, Eq. 30a) is nonzero only
for :math:`i < k` (causal); every causal entry is kept in the pattern, explicit
zeros included, so that OSQP's ``update(Ax=...)`` can write any value. The
``out_lo`` rows carry only lower bounds and the ``out_hi`` rows only upper
bounds, so the slack enters as :math:`Y + \epsilon \ge lo` and
:math:`Y - \epsilon \le hi`.

Every entry of :math:`A` is read from one source vector
``[S.ravel() (4 (N_p + 1)) | 1.0 | -1.0]`` through :attr:`QPLayout.a_src`, so a
step rewrites the values with a single gather. The cost matrix :math:`P` is
the upper triangle of the dense ``N_c x N_c`` block of :math:`\Delta u` plus
the slack's diagonal entry (kept even when its weight is 0).
"""

from __future__ import annotations

import numpy as np

from espp_traffic.control.lateral_model import N_LATERAL_STATES, LateralState

__all__ = ["QPLayout", "csc_pattern"]


def csc_pattern(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row and column indices of ``mask``'s entries in CSC order, and ``indptr``."""
    cols, rows = np.nonzero(mask.T)  # column-major: sorted by column, then row
    indptr = np.concatenate(([0], np.cumsum(mask.sum(axis=0)))).astype(np.int64)
    return rows, cols, indptr


class QPLayout:
    r"""Index arithmetic of the QP for horizons ``n_p``, ``n_c`` (see the module docstring).

    Attributes
    ----------
    n_var, n_rows
        Number of variables and constraint rows.
    row_u, row_eps, row_lo, row_hi
        First row of the ``u``, ``eps``, ``out_lo`` and ``out_hi`` blocks
        (the ``du`` block starts at row 0).
    src_one, src_minus_one
        Positions of the constants 1 and -1 in the source vector of ``A``.
    a_rows, a_cols, a_indptr, a_src
        CSC pattern of ``A`` and, per stored entry, its position in the source
        vector.
    p_rows, p_cols, p_indptr
        CSC pattern of the upper triangle of ``P``.
    theta_y_idx
        (n_p, n_c) flat indices into ``S.ravel()`` of :math:`\Theta` for ``Y``.
    theta_w_idx
        (2 n_p, n_c) flat indices into the tracked columns ``(Y, psi)`` of
        ``S`` (shape (n_p + 1, 2), raveled): the tracked rows of
        :math:`\Theta` in (step, channel) order.
    """

    def __init__(self, n_p: int, n_c: int) -> None:
        n_x = N_LATERAL_STATES
        iy = int(LateralState.Y)
        self.n_p, self.n_c = n_p, n_c
        # Theta[k, :, i] = S[k + 1 - i] (row k is prediction step k + 1; S[0] = 0).
        kk, ii = np.meshgrid(np.arange(n_p), np.arange(n_c), indexing="ij")
        toeplitz_idx = np.maximum(kk + 1 - ii, 0)
        causal = (kk + 1 - ii) > 0  # (n_p, n_c): entries that can be nonzero
        self.theta_y_idx = toeplitz_idx * n_x + iy  # (n_p, n_c)
        self.theta_w_idx = (toeplitz_idx[:, None, :] * 2 + np.arange(2)[None, :, None]).reshape(
            2 * n_p, n_c
        )

        # Constraint rows: [du (n_c) | u (n_c) | eps (1) | out_lo (4 n_p) | out_hi (4 n_p)].
        n_out = n_x * n_p
        self.row_u = n_c
        self.row_eps = 2 * n_c
        self.row_lo = 2 * n_c + 1
        self.row_hi = self.row_lo + n_out
        self.n_rows = self.row_hi + n_out
        self.n_var = n_c + 1

        # Source of every A entry: [S.ravel() (4 (n_p + 1)) | 1.0 | -1.0].
        n_s = n_x * (n_p + 1)
        self.n_src = n_s + 2
        self.src_one, self.src_minus_one = n_s, n_s + 1
        one, minus_one = self.src_one, self.src_minus_one
        src = np.full((self.n_rows, self.n_var), -1, dtype=np.int64)
        src[:n_c, :n_c][np.eye(n_c, dtype=bool)] = one  # (30c)
        src[self.row_u : self.row_u + n_c, :n_c][np.tril(np.ones((n_c, n_c), bool))] = one
        src[self.row_eps, n_c] = one
        # The slack softens the lateral-position rows only: Y + eps >= lo, Y - eps <= hi.
        src[self.row_lo + iy : self.row_hi : n_x, n_c] = one
        src[self.row_hi + iy :: n_x, n_c] = minus_one
        # Structural pattern of Theta: every causal entry, explicit zeros kept.
        s_index = toeplitz_idx[:, None, :] * n_x + np.arange(n_x)[None, :, None]
        s_index = np.where(causal[:, None, :], s_index, -1).reshape(n_out, n_c)
        src[self.row_lo : self.row_hi, :n_c] = s_index
        src[self.row_hi :, :n_c] = s_index
        self.a_rows, self.a_cols, self.a_indptr = csc_pattern(src >= 0)
        self.a_src = src[self.a_rows, self.a_cols]

        # P: upper triangle of the du block, plus the eps diagonal (explicit even if 0).
        p_mask = np.zeros((self.n_var, self.n_var), dtype=bool)
        p_mask[:n_c, :n_c] = np.triu(np.ones((n_c, n_c), dtype=bool))
        p_mask[n_c, n_c] = True
        self.p_rows, self.p_cols, self.p_indptr = csc_pattern(p_mask)

        self.u_rows = slice(self.row_u, self.row_u + n_c)
        self.lo_rows = slice(self.row_lo, self.row_hi)
        self.hi_rows = slice(self.row_hi, self.n_rows)
