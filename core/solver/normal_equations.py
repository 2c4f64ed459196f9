"""The weighted least-squares system of AGIS-lite: J x = r with J = [B (sources) | A (attitude)].

Observations are rows of two angles (AL, AC) with weights w = (1, (sigma_AL/sigma_AC)^2). Unknowns: 5 per
source, then 3 per attitude spline coefficient (index 3 n + axis). The operators never form J: compiled
single-pass loops gather with the source and spline indices and scatter into the unknowns. Every loop runs on
all cores (numba `prange`): gathers write one row per observation; scatters give each thread a contiguous
range of observations and its own accumulator, summed at the end, so the result does not depend on the
scheduling
(the number of parts is passed in from Python: a compiled get_num_threads() call could not be cached).
"""

from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange
from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded

from core.solver.splines import basis_nb

ATTITUDE_BANDWIDTH = 11  # 4 consecutive coefficients x 3 axes = 12 unknowns per observation
# A source whose 5x5 normal matrix has a larger condition number is not solvable (too few or degenerate data).
CONDITION_LIMIT = 1e12


class SingularSystemError(ValueError):
    """The attitude normal equations are singular: some knot intervals have too few observations."""


@njit(cache=True, inline="always")
def _attitude_terms(axes, i, t0, t1, t2):
    """(AL, AC) change of observation i for a small SRS rotation theta = (t0, t1, t2), from its compact axes
    (cos phi, sin phi, tan zeta): AL row (tan zeta cos phi, tan zeta sin phi, -1), AC row (-sin phi, cos phi, 0)."""
    cp, sp, tz = axes[i, 0], axes[i, 1], axes[i, 2]
    return tz * (cp * t0 + sp * t1) - t2, cp * t1 - sp * t0


@njit(cache=True, inline="always")
def _attitude_gradient(axes, i, w_al, w_ac):
    """The transpose of _attitude_terms: the SRS-rotation gradient (3 values) of weighted residuals (w_al, w_ac)."""
    cp, sp, tz = axes[i, 0], axes[i, 1], axes[i, 2]
    return w_al * tz * cp - w_ac * sp, w_al * tz * sp + w_ac * cp, -w_al


@njit(cache=True, inline="always")
def _theta(x_att, f, w0, w1, w2, w3, c):
    return w0 * x_att[f, c] + w1 * x_att[f + 1, c] + w2 * x_att[f + 2, c] + w3 * x_att[f + 3, c]


@njit(cache=True)
def _ranges(m, parts):
    edges = np.empty(parts + 1, np.int64)
    for p in range(parts + 1):
        edges[p] = (m * p) // parts
    return edges


@njit(cache=True, parallel=True)
def _sum_parts(parts_array):
    out = np.zeros(parts_array.shape[1:])
    for n in prange(parts_array.shape[1]):
        for p in range(parts_array.shape[0]):
            out[n] += parts_array[p, n]
    return out


@njit(cache=True, parallel=True)
def _apply(src, a_src, knot_u, n_int, axes, x_src, x_att, use_sources, use_attitude):
    m = src.shape[0]
    out = np.zeros((m, 2))
    for i in prange(m):
        if use_sources:
            s = src[i]
            for k in range(5):
                out[i, 0] += a_src[i, 0, k] * x_src[s, k]
                out[i, 1] += a_src[i, 1, k] * x_src[s, k]
        if use_attitude:
            f, w0, w1, w2, w3 = basis_nb(knot_u[i], n_int)
            d_al, d_ac = _attitude_terms(axes, i, _theta(x_att, f, w0, w1, w2, w3, 0),
                                         _theta(x_att, f, w0, w1, w2, w3, 1), _theta(x_att, f, w0, w1, w2, w3, 2))
            out[i, 0] += d_al
            out[i, 1] += d_ac
    return out


@njit(cache=True, parallel=True)
def _scatter(src, a_src, knot_u, n_int, axes, row_w, y, x_src, x_att, product, n_src, n_coef, use_attitude, parts):
    """J^T W y for k right-hand sides y (k, M, 2), or with `product` J^T W J x for k vectors x_src (k, n_src, 5),
    x_att (k, n_coef, 3), computed observation by observation without storing J x. Returns (k, n_src, 5),
    (k, n_coef, 3)."""
    k_vec = x_src.shape[0] if product else y.shape[0]
    edges = _ranges(src.shape[0], parts)
    g_src = np.zeros((parts, k_vec, n_src, 5))
    g_att = np.zeros((parts, k_vec, n_coef if use_attitude else 0, 3))
    for p in prange(parts):
        for i in range(edges[p], edges[p + 1]):
            s = src[i]
            f, w0, w1, w2, w3 = basis_nb(knot_u[i], n_int)
            for v in range(k_vec):
                if product:
                    al = ac = 0.0
                    for k in range(5):
                        al += a_src[i, 0, k] * x_src[v, s, k]
                        ac += a_src[i, 1, k] * x_src[v, s, k]
                    if use_attitude:
                        xa = x_att[v]
                        d_al, d_ac = _attitude_terms(axes, i, _theta(xa, f, w0, w1, w2, w3, 0),
                                                     _theta(xa, f, w0, w1, w2, w3, 1),
                                                     _theta(xa, f, w0, w1, w2, w3, 2))
                        al += d_al
                        ac += d_ac
                    w_al, w_ac = row_w[0] * al, row_w[1] * ac
                else:
                    w_al, w_ac = row_w[0] * y[v, i, 0], row_w[1] * y[v, i, 1]
                for k in range(5):
                    g_src[p, v, s, k] += a_src[i, 0, k] * w_al + a_src[i, 1, k] * w_ac
                if use_attitude:
                    g0, g1, g2 = _attitude_gradient(axes, i, w_al, w_ac)
                    ga = g_att[p, v]
                    for j, w in ((0, w0), (1, w1), (2, w2), (3, w3)):
                        ga[f + j, 0] += w * g0
                        ga[f + j, 1] += w * g1
                        ga[f + j, 2] += w * g2
    return _sum_parts(g_src), _sum_parts(g_att)


@njit(cache=True, parallel=True)
def _source_blocks(src, a_src, row_w, n_src, parts):
    edges = _ranges(src.shape[0], parts)
    blocks = np.zeros((parts, n_src, 5, 5))
    for p in prange(parts):
        for i in range(edges[p], edges[p + 1]):
            s = src[i]
            for r in range(2):
                for a in range(5):
                    wa = row_w[r] * a_src[i, r, a]
                    for b in range(5):
                        blocks[p, s, a, b] += wa * a_src[i, r, b]
    return _sum_parts(blocks)


@njit(cache=True, parallel=True)
def _attitude_band(knot_u, n_int, axes, row_w, n_coef, u, parts):
    edges = _ranges(knot_u.shape[0], parts)
    band = np.zeros((parts, 3 * n_coef, u + 1))  # per thread, band[p, col, u + row - col]
    for p in prange(parts):
        local = np.empty((2, 12))
        for i in range(edges[p], edges[p + 1]):
            f, w0, w1, w2, w3 = basis_nb(knot_u[i], n_int)
            for r in range(2):  # the AL (r = 0) and AC (r = 1) attitude rows times the spline weights
                g0, g1, g2 = _attitude_gradient(axes, i, 1.0 - r, float(r))
                for j, w in ((0, w0), (1, w1), (2, w2), (3, w3)):
                    local[r, 3 * j], local[r, 3 * j + 1], local[r, 3 * j + 2] = w * g0, w * g1, w * g2
            col0 = 3 * f
            for q in range(12):
                for pp in range(q + 1):
                    v = row_w[0] * local[0, pp] * local[0, q] + row_w[1] * local[1, pp] * local[1, q]
                    band[p, col0 + q, u + pp - q] += v
    return _sum_parts(band).T.copy()


_NONE_SRC = np.zeros((0, 5))
_NONE_ATT = np.zeros((0, 3))
_NONE_Y = np.zeros((0, 0, 2))
_NONE_SRC_K = np.zeros((0, 0, 5))
_NONE_ATT_K = np.zeros((0, 0, 3))


@dataclass
class LinearSystem:
    """Design equations of M observations: J x = B x_s + A x_a with compact rows.

    source_partials (M, 2, 5); knot_u (M,): the spline knot coordinate of each observation (see
    AttitudeSplines.knot_coordinate); attitude_axes (M, 3): (cos phi, sin phi, tan zeta), from which the
    attitude rows (tan zeta cos phi, tan zeta sin phi, -1) (AL) and (-sin phi, cos phi, 0) (AC) follow.
    """

    source_index: np.ndarray  # int32 (M,)
    source_partials: np.ndarray  # (M, 2, 5)
    knot_u: np.ndarray  # float64 (M,)
    attitude_axes: np.ndarray  # (M, 3)
    row_weights: np.ndarray  # (2,) weights of the AL and AC rows
    n_sources: int
    n_intervals: int
    fit_attitude: bool = True
    # Optional diagonal prior weights (n_sources, 5) added to the normal matrix (prior value 0: the truth): a
    # reference source's known parallax is its parallax partials set to 0 and a prior weight of 1 there.
    source_prior: np.ndarray = None

    @property
    def n_coefficients(self):
        return self.n_intervals + 3

    def _gather(self, x_src, x_att, use_sources, use_attitude):
        return _apply(self.source_index, self.source_partials, self.knot_u, self.n_intervals, self.attitude_axes,
                      _NONE_SRC if x_src is None else x_src, _NONE_ATT if x_att is None else x_att,
                      use_sources, use_attitude)

    def apply(self, x_src, x_att):
        """J x = B x_s + A x_a, (M, 2); the attitude part only when it is fitted."""
        return self._gather(x_src, x_att, True, self.fit_attitude)

    def apply_sources(self, x_src):
        """B x_s, (M, 2)."""
        return self._gather(x_src, None, True, False)

    def apply_attitude(self, x_att):
        """A x_a, (M, 2) for coefficients (n_coefficients, 3)."""
        return self._gather(None, x_att, False, True)

    def scatter(self, y):
        """(B^T W y (n_sources, 5), A^T W y (n_coefficients, 3), or (0, 3) when the attitude is not fitted)."""
        g_src, g_att = _scatter(self.source_index, self.source_partials, self.knot_u, self.n_intervals,
                                self.attitude_axes, self.row_weights, y[None], _NONE_SRC_K, _NONE_ATT_K, False,
                                self.n_sources, self.n_coefficients, self.fit_attitude, numba.get_num_threads())
        return g_src[0], g_att[0]

    def normal_products(self, x_src, x_att):
        """J^T W J x for k vectors at once (x_src (k, n_sources, 5), x_att (k, n_coefficients, 3)), in one pass
        over the observations (J x is never stored); returns arrays of the same shapes."""
        g_src, g_att = _scatter(self.source_index, self.source_partials, self.knot_u, self.n_intervals,
                                self.attitude_axes, self.row_weights, _NONE_Y, np.ascontiguousarray(x_src),
                                np.ascontiguousarray(x_att), True, self.n_sources, self.n_coefficients,
                                self.fit_attitude, numba.get_num_threads())
        if self.source_prior is not None:
            g_src += self.source_prior * x_src
        return g_src, g_att

    def normal_product(self, x_src, x_att):
        """J^T W J x for one vector: (sources (n_sources, 5), attitude (n_coefficients, 3))."""
        g_src, g_att = self.normal_products(x_src[None], x_att[None])
        return g_src[0], g_att[0]

    def weighted_square(self, y):
        """y^T W y over all rows."""
        return float(np.sum(y * y * self.row_weights))

    def source_blocks(self):
        """Per-source normal matrices B_i^T W B_i, (n_sources, 5, 5)."""
        blocks = _source_blocks(self.source_index, self.source_partials, self.row_weights, self.n_sources,
                                numba.get_num_threads())
        if self.source_prior is not None:
            blocks += np.einsum("na,ab->nab", self.source_prior, np.eye(5))
        return blocks

    def attitude_band(self):
        """A^T W A in LAPACK upper banded storage, (ATTITUDE_BANDWIDTH + 1, 3 n_coefficients)."""
        return _attitude_band(self.knot_u, self.n_intervals, self.attitude_axes, self.row_weights,
                              self.n_coefficients, ATTITUDE_BANDWIDTH, numba.get_num_threads())


class SourceBlockInverse:
    """Exact inverses of the per-source 5x5 normal blocks B_i^T W B_i of a system; unsolvable sources get 0."""

    def __init__(self, system):
        blocks = system.source_blocks()
        eigenvalues = np.linalg.eigvalsh(blocks)  # ascending; the 2-norm condition number of an SPD block
        self.solvable = (eigenvalues[:, 0] > 0) & (eigenvalues[:, -1] < CONDITION_LIMIT * eigenvalues[:, 0])
        blocks[~self.solvable] = np.eye(5)
        self.source_inverse = np.linalg.inv(blocks)

    def solve_sources(self, rhs):
        out = np.einsum("nab,nb->na", self.source_inverse, rhs)
        out[~self.solvable] = 0.0
        return out


class AttitudeBandInverse:
    """A^T W A from its banded storage (see LinearSystem.attitude_band, or a sum of such bands over chunks of
    sources), Cholesky-factored; solves for attitude vectors (n_coefficients, 3)."""

    def __init__(self, band):
        try:
            self.factor = cholesky_banded(band, lower=False)
        except LinAlgError:
            raise SingularSystemError(
                "the attitude cannot be determined: some attitude knot intervals have too few observations; "
                "use more sources, a longer period or a longer knot_seconds") from None

    def solve(self, rhs):
        return cho_solve_banded((self.factor, False), rhs.reshape(-1)).reshape(-1, 3)


class BlockPreconditioner(SourceBlockInverse):
    """Exact inverses of the diagonal blocks: batched 5x5 source solves and a banded Cholesky of A^T W A."""

    def __init__(self, system):
        super().__init__(system)
        self.system = system
        self.attitude = AttitudeBandInverse(system.attitude_band()) if system.fit_attitude else None

    def solve_attitude(self, rhs):
        if self.attitude is None:
            return np.zeros_like(rhs)
        return self.attitude.solve(rhs)
