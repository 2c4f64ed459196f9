"""The weighted least-squares system of AGIS-lite: J x = r with J = [B (sources) | A (attitude)].

Observations are rows of two angles (AL, AC) with weights w = (1, (sigma_AL/sigma_AC)^2). Unknowns: 5 per
source, then 3 per attitude spline coefficient (index 3 n + axis). The operators never form J: compiled
single-pass loops gather with the source and spline indices and scatter into the unknowns (a serial loop
over observations in numba is ~20x faster than numpy gathers plus np.bincount scatters; bench/solve.py).
"""

from dataclasses import dataclass

import numba
import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded

ATTITUDE_BANDWIDTH = 11  # 4 consecutive coefficients x 3 axes = 12 unknowns per observation


@numba.njit(cache=True, nogil=True)
def _apply(src, a_src, first, w_spl, axes, x_src, x_att, fit_attitude):
    m = src.shape[0]
    out = np.zeros((m, 2))
    for i in range(m):
        s = src[i]
        for r in range(2):
            acc = 0.0
            for k in range(5):
                acc += a_src[i, r, k] * x_src[s, k]
            if fit_attitude:
                for j in range(4):
                    n = first[i] + j
                    acc += w_spl[i, j] * (axes[i, r, 0] * x_att[n, 0] + axes[i, r, 1] * x_att[n, 1]
                                          + axes[i, r, 2] * x_att[n, 2])
            out[i, r] = acc
    return out


@numba.njit(cache=True, nogil=True)
def _scatter(src, a_src, first, w_spl, axes, row_w, y, n_src, n_coef, fit_attitude):
    g_src = np.zeros((n_src, 5))
    g_att = np.zeros((n_coef, 3))
    for i in range(src.shape[0]):
        s = src[i]
        for r in range(2):
            wy = row_w[r] * y[i, r]
            if wy == 0.0:
                continue
            for k in range(5):
                g_src[s, k] += a_src[i, r, k] * wy
            if fit_attitude:
                for j in range(4):
                    n = first[i] + j
                    wj = w_spl[i, j] * wy
                    for c in range(3):
                        g_att[n, c] += axes[i, r, c] * wj
    return g_src, g_att


@numba.njit(cache=True, nogil=True)
def _source_blocks(src, a_src, row_w, n_src):
    blocks = np.zeros((n_src, 5, 5))
    for i in range(src.shape[0]):
        s = src[i]
        for r in range(2):
            for a in range(5):
                wa = row_w[r] * a_src[i, r, a]
                for b in range(5):
                    blocks[s, a, b] += wa * a_src[i, r, b]
    return blocks


@numba.njit(cache=True, nogil=True)
def _attitude_band(first, w_spl, axes, row_w, n_coef, u):
    band = np.zeros((u + 1, 3 * n_coef))
    local = np.empty((2, 12))
    for i in range(first.shape[0]):
        for r in range(2):
            for j in range(4):
                for c in range(3):
                    local[r, 3 * j + c] = w_spl[i, j] * axes[i, r, c]
        col0 = 3 * first[i]
        for p in range(12):
            for q in range(p, 12):
                v = row_w[0] * local[0, p] * local[0, q] + row_w[1] * local[1, p] * local[1, q]
                band[u + p - q, col0 + q] += v
    return band


@dataclass
class LinearSystem:
    source_index: np.ndarray  # int32 (M,)
    source_partials: np.ndarray  # (M, 2, 5)
    spline_first: np.ndarray  # int32 (M,)
    spline_weights: np.ndarray  # (M, 4)
    attitude_axes: np.ndarray  # (M, 2, 3)
    row_weights: np.ndarray  # (2,) weights of the AL and AC rows
    n_sources: int
    n_coefficients: int
    fit_attitude: bool = True

    def apply(self, x_src, x_att):
        """J x = B x_s + A x_a, (M, 2); the attitude part only when it is fitted."""
        return _apply(self.source_index, self.source_partials, self.spline_first, self.spline_weights,
                      self.attitude_axes, x_src, x_att, self.fit_attitude)

    def apply_sources(self, x_src):
        """B x_s, (M, 2)."""
        return _apply(self.source_index, self.source_partials, self.spline_first, self.spline_weights,
                      self.attitude_axes, x_src, np.zeros((self.n_coefficients, 3)), False)

    def apply_attitude(self, x_att):
        """A x_a, (M, 2) for coefficients (n_coefficients, 3)."""
        return self.apply(np.zeros((self.n_sources, 5)), x_att) if self.fit_attitude else np.zeros(
            (len(self.source_index), 2))

    def scatter(self, y):
        """(B^T W y (n_sources, 5), A^T W y (n_coefficients, 3))."""
        return _scatter(self.source_index, self.source_partials, self.spline_first, self.spline_weights,
                        self.attitude_axes, self.row_weights, y, self.n_sources, self.n_coefficients,
                        self.fit_attitude)

    def scatter_sources(self, y):
        """B^T W y, (n_sources, 5)."""
        return self.scatter(y)[0]

    def scatter_attitude(self, y):
        """A^T W y, (n_coefficients, 3)."""
        return self.scatter(y)[1]

    def source_blocks(self):
        """Per-source normal matrices B_i^T W B_i, (n_sources, 5, 5)."""
        return _source_blocks(self.source_index, self.source_partials, self.row_weights, self.n_sources)

    def attitude_band(self):
        """A^T W A in LAPACK upper banded storage, (ATTITUDE_BANDWIDTH + 1, 3 n_coefficients)."""
        return _attitude_band(self.spline_first, self.spline_weights, self.attitude_axes, self.row_weights,
                              self.n_coefficients, ATTITUDE_BANDWIDTH)


class BlockPreconditioner:
    """Exact inverses of the diagonal blocks: batched 5x5 source solves and a banded Cholesky of A^T W A."""

    def __init__(self, system):
        self.system = system
        blocks = system.source_blocks()
        self.solvable = np.linalg.cond(blocks) < 1e12
        blocks[~self.solvable] = np.eye(5)
        self.source_inverse = np.linalg.inv(blocks)
        self.attitude_factor = cholesky_banded(system.attitude_band(), lower=False) if system.fit_attitude else None

    def solve_sources(self, rhs):
        out = np.einsum("nab,nb->na", self.source_inverse, rhs)
        out[~self.solvable] = 0.0
        return out

    def solve_attitude(self, rhs):
        if self.attitude_factor is None:
            return np.zeros_like(rhs)
        return cho_solve_banded((self.attitude_factor, False), rhs.reshape(-1)).reshape(-1, 3)
