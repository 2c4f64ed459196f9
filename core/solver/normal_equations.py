"""The weighted least-squares system of AGIS-lite: J x = r with J = [B (sources) | A (attitude)].

Observations are rows of two angles (AL, AC) with weights w = (1, (sigma_AL/sigma_AC)^2). Unknowns: 5 per
source, then 3 per attitude spline coefficient (index 3 n + axis). The operators below never form J: they
gather with the source and spline indices and scatter with np.bincount (no Python loop over observations).
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cholesky_banded, cho_solve_banded

ATTITUDE_BANDWIDTH = 11  # 4 consecutive coefficients x 3 axes = 12 unknowns per observation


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

    # --- products -------------------------------------------------------------------------------------
    def apply_sources(self, x_src):
        """B x_s, (M, 2)."""
        return np.einsum("mrk,mk->mr", self.source_partials, x_src[self.source_index])

    def apply_attitude(self, x_att):
        """A x_a, (M, 2) for coefficients (n_coefficients, 3)."""
        out = np.zeros((len(self.source_index), 2))
        for j in range(4):
            theta = x_att[self.spline_first + j]  # (M, 3)
            out += self.spline_weights[:, j, None] * np.einsum("mrc,mc->mr", self.attitude_axes, theta)
        return out

    def scatter_sources(self, y):
        """B^T W y, (n_sources, 5)."""
        wy = y * self.row_weights
        per_obs = np.einsum("mrk,mr->mk", self.source_partials, wy)
        return np.stack([np.bincount(self.source_index, per_obs[:, k], self.n_sources) for k in range(5)], axis=-1)

    def scatter_attitude(self, y):
        """A^T W y, (n_coefficients, 3)."""
        wy = y * self.row_weights
        per_axis = np.einsum("mrc,mr->mc", self.attitude_axes, wy)
        out = np.zeros((self.n_coefficients, 3))
        for j in range(4):
            for c in range(3):
                out[:, c] += np.bincount(self.spline_first + j, self.spline_weights[:, j] * per_axis[:, c],
                                         self.n_coefficients)
        return out

    # --- diagonal blocks --------------------------------------------------------------------------------
    def source_blocks(self):
        """Per-source normal matrices B_i^T W B_i, (n_sources, 5, 5)."""
        blocks = np.zeros((self.n_sources, 5, 5))
        for a in range(5):
            for b in range(a, 5):
                v = np.einsum("mr,mr,r->m", self.source_partials[:, :, a], self.source_partials[:, :, b],
                              self.row_weights)
                blocks[:, a, b] = blocks[:, b, a] = np.bincount(self.source_index, v, self.n_sources)
        return blocks

    def attitude_band(self):
        """A^T W A in LAPACK upper banded storage, (ATTITUDE_BANDWIDTH + 1, 3 n_coefficients)."""
        n = 3 * self.n_coefficients
        u = ATTITUDE_BANDWIDTH
        band = np.zeros((u + 1, n))
        col0 = 3 * self.spline_first.astype(np.int64)
        for p in range(12):
            jp, cp = divmod(p, 3)
            for q in range(p, 12):
                jq, cq = divmod(q, 3)
                v = self.spline_weights[:, jp] * self.spline_weights[:, jq] * np.einsum(
                    "mr,mr,r->m", self.attitude_axes[:, :, cp], self.attitude_axes[:, :, cq], self.row_weights)
                band[u + p - q] += np.bincount(col0 + q, v, n)
        return band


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
