"""AGIS-lite iterations on the linear system of core.solver.normal_equations: deflated preconditioned conjugate
gradients and simple (block Gauss-Seidel) iteration, both from x = 0, and the frame (orientation + spin) fit.

The solution is defined only up to a rigid rotation of the source frame (orientation eps, spin omega: 6
degrees of freedom), which the attitude absorbs almost exactly. PCG therefore deflates those 6 directions:
each is a frame rotation of the sources plus the attitude that best compensates it, and the coarse 6x6
problem on them is solved exactly at the start and kept out of every search direction (Saad et al. 2000,
SIAM J. Sci. Comput. 21, 1909). Both solvers stop on the same criterion, which sees only the frame-free
solution: the largest change of any source unknown over one iteration, after the best-fitting frame rotation
of that change is removed, below `tolerance_uas`. A run that reaches `max_iterations` first ends with
`converged = False`.

Units: residuals and unknowns in uas (uas/yr for proper motions; attitude coefficients in uas).
"""

import copy
from dataclasses import dataclass, field

import numpy as np

from core.physics.grem import normal_triad
from core.solver.normal_equations import BlockPreconditioner

CRITERION = "max |frame-free change of a source unknown| over one iteration (uas, uas/yr)"


@dataclass
class Solution:
    source_uas: np.ndarray  # (n_sources, 5)
    attitude_uas: np.ndarray  # (n_coefficients, 3)
    convergence: list = field(default_factory=list)  # dicts: iteration, max_update_uas, rms_residual_uas
    solvable: np.ndarray = None  # bool (n_sources,): enough observations for a 5-parameter solution
    converged: bool = True
    criterion_value: float = 0.0

    @property
    def iterations(self):
        return len(self.convergence)

    def summary(self, tolerance_uas):
        """The convergence keys of stats.json."""
        return {"converged": bool(self.converged), "convergence_criterion": CRITERION,
                "criterion_value_uas": float(self.criterion_value), "tolerance_uas": float(tolerance_uas),
                "iterations": self.iterations}


def frame_rotation_design(ra_rad, dec_rad):
    """Partials of (alpha*, delta) of sources with respect to a frame rotation vector, (N, 2, 3).

    A rotation eps moves u by eps x u: d alpha* = eps . e_delta, d delta = -eps . e_alpha; a spin omega acts the
    same way on the proper motions.
    """
    e_alpha, e_delta, _ = normal_triad(ra_rad, dec_rad)
    return np.stack([e_delta, -e_alpha], axis=1)


class Frame:
    """Least-squares frame rotation (orientation eps in uas, spin omega in uas/yr) of source errors (N, 5).

    `weights` (N,) selects and weights the sources that define the frame (default: all, equally).
    """

    def __init__(self, ra_rad, dec_rad, weights=None):
        self.design = frame_rotation_design(ra_rad, dec_rad)  # (N, 2, 3)
        self.weights = np.ones(len(ra_rad)) if weights is None else np.asarray(weights, dtype=float)
        self.normal = np.einsum("n,nri,nrj->ij", self.weights, self.design, self.design)

    def fit(self, errors_uas):
        """(eps, omega), each (3,)."""
        eps = np.linalg.solve(self.normal, np.einsum("n,nri,nr->i", self.weights, self.design, errors_uas[:, 0:2]))
        omega = np.linalg.solve(self.normal, np.einsum("n,nri,nr->i", self.weights, self.design, errors_uas[:, 3:5]))
        return eps, omega

    def restricted(self, mask):
        """The same frame defined by the sources where `mask` is true only."""
        out = copy.copy(self)
        out.weights = self.weights * mask
        out.normal = np.einsum("n,nri,nrj->ij", out.weights, out.design, out.design)
        return out

    def vectors(self):
        """The 6 unit rotations as source vectors (6, N, 5): orientation about x, y, z, then spin."""
        out = np.zeros((6,) + (self.design.shape[0], 5))
        for j in range(3):
            out[j, :, 0:2] = self.design[:, :, j]
            out[3 + j, :, 3:5] = self.design[:, :, j]
        return out

    def remove(self, errors_uas):
        """(eps, omega, errors with that rotation removed)."""
        eps, omega = self.fit(errors_uas)
        cleaned = errors_uas.copy()
        cleaned[:, 0:2] -= self.design @ eps
        cleaned[:, 3:5] -= self.design @ omega
        return eps, omega, cleaned


def fit_frame(ra_rad, dec_rad, errors_uas, weights=None):
    """Least-squares orientation eps (uas) and spin omega (uas/yr) of errors (N, 5); returns (eps, omega, cleaned)."""
    return Frame(ra_rad, dec_rad, weights).remove(errors_uas)


def _rms(system, rr, b_src, b_att, x_src, x_att, nx_src, nx_att):
    """rms of the weighted observation residual r - J x from r^T W r - 2 x^T b + x^T N x (b = J^T W r)."""
    square = (rr - 2.0 * (np.sum(x_src * b_src) + np.sum(x_att * b_att))
              + np.sum(x_src * nx_src) + np.sum(x_att * nx_att))
    return float(np.sqrt(max(square, 0.0) / max(system.source_index.shape[0], 1)))


def _frame_free_change(frame, change_src, solvable):
    if frame is None:
        return float(np.abs(change_src[solvable]).max(initial=0.0))
    return float(np.abs(frame.remove(change_src)[2][solvable]).max(initial=0.0))


def _solvable_frame(frame, solvable):
    """The frame restricted to the solvable sources (None when too few remain to define it)."""
    if frame is None or np.count_nonzero(solvable) < 3:
        return None
    return frame.restricted(solvable)


def _record(history, iteration, update, rms, progress, max_iterations, tolerance_uas):
    """Append one iteration to the history and report progress once per iteration: the fraction of the way
    from the first criterion value down to the tolerance on a log scale (or of the iteration limit, if more)."""
    history.append({"iteration": iteration, "max_update_uas": float(update), "rms_residual_uas": rms})
    if progress:
        first = history[0]["max_update_uas"]
        towards = (1.0 if min(first, update) <= tolerance_uas
                   else np.log(first / update) / np.log(first / tolerance_uas))
        progress(float(min(max(towards, iteration / max_iterations, 0.0), 1.0)))


def _sources_only(system, residual_uas, pre):
    """The attitude is not fitted: one exact 5x5 solve per source."""
    x_src = pre.solve_sources(system.scatter(residual_uas)[0])
    e = residual_uas - system.apply_sources(x_src)
    rms = float(np.sqrt(system.weighted_square(e) / max(e.shape[0], 1)))
    history = [{"iteration": 1, "max_update_uas": float(np.abs(x_src).max(initial=0.0)), "rms_residual_uas": rms}]
    return Solution(x_src, np.zeros((system.n_coefficients, 3)), history, pre.solvable, True, 0.0)


def solve_simple_iteration(system, residual_uas, max_iterations=200, tolerance_uas=1e-4, progress=None,
                           preconditioner=None, frame=None):
    """Alternate exact source and attitude block solves until the frame-free change is below the tolerance.

    `frame` (a Frame over the system's sources) defines the frame-free change; None uses the raw change.
    """
    pre = preconditioner or BlockPreconditioner(system)
    if not system.fit_attitude:
        return _sources_only(system, residual_uas, pre)
    frame = _solvable_frame(frame, pre.solvable)
    b_src, b_att = system.scatter(residual_uas)
    rr = system.weighted_square(residual_uas)
    x_src = np.zeros((system.n_sources, 5))
    x_att = np.zeros((system.n_coefficients, 3))
    zero_src, zero_att = np.zeros_like(x_src), np.zeros_like(x_att)
    history = []
    value = np.inf
    for iteration in range(1, max_iterations + 1):
        new_src = pre.solve_sources(b_src - system.normal_product(zero_src, x_att)[0])
        new_att = pre.solve_attitude(b_att - system.normal_product(new_src, zero_att)[1])
        value = _frame_free_change(frame, new_src - x_src, pre.solvable)
        x_src, x_att = new_src, new_att
        nx_src, nx_att = system.normal_product(x_src, x_att)
        _record(history, iteration, value, _rms(system, rr, b_src, b_att, x_src, x_att, nx_src, nx_att), progress,
                max_iterations, tolerance_uas)
        if value < tolerance_uas:
            break
    return Solution(x_src, x_att, history, pre.solvable, bool(value < tolerance_uas), value)


def deflation_space(system, pre, frame):
    """The 6 frame directions W (sources rotated, attitude compensating), N W and the coarse matrix W^T N W:
    (w_src, w_att, nw_src, nw_att, coarse). `frame` should be restricted to the solvable sources. It depends
    on the system only, so refits of several right-hand sides share it."""
    w_src = frame.vectors() * (frame.weights > 0)[None, :, None]
    zero_att = np.zeros((6, system.n_coefficients, 3))
    coupling = system.normal_products(w_src, zero_att)[1]  # A^T W B w
    w_att = -np.stack([pre.solve_attitude(c) for c in coupling])
    n_src, n_att = system.normal_products(w_src, w_att)
    coarse = np.einsum("jna,kna->jk", w_src, n_src) + np.einsum("jna,kna->jk", w_att, n_att)
    return w_src, w_att, n_src, n_att, 0.5 * (coarse + coarse.T)


def _combine(c, w_src, w_att):
    return np.einsum("j,jna->na", c, w_src), np.einsum("j,jna->na", c, w_att)


def _dots(w_src, w_att, v_src, v_att):
    return np.einsum("jna,na->j", w_src, v_src) + np.einsum("jna,na->j", w_att, v_att)


def solve_pcg(system, residual_uas, max_iterations=200, tolerance_uas=1e-4, progress=None, preconditioner=None,
              frame=None, deflation=None):
    """Deflated conjugate gradients on J^T W J x = J^T W r with the block-diagonal preconditioner.

    `frame` (a Frame over the system's sources) gives the 6 directions to deflate and defines the frame-free
    change of the stopping criterion; None runs plain PCG on the raw change. `deflation` (from
    `deflation_space`) saves recomputing the directions for another right-hand side of the same system.
    """
    pre = preconditioner or BlockPreconditioner(system)
    if not system.fit_attitude:
        return _sources_only(system, residual_uas, pre)
    frame = _solvable_frame(frame, pre.solvable)
    b_src, b_att = system.scatter(residual_uas)
    rr = system.weighted_square(residual_uas)
    x_src, x_att = np.zeros_like(b_src), np.zeros_like(b_att)
    nx_src, nx_att = np.zeros_like(b_src), np.zeros_like(b_att)  # N x, kept up to date
    if frame is not None:
        w_src, w_att, nw_src, nw_att, coarse = deflation or deflation_space(system, pre, frame)

        def project(v_src, v_att):  # v - W E^-1 (N W)^T v
            d_src, d_att = _combine(np.linalg.solve(coarse, _dots(nw_src, nw_att, v_src, v_att)), w_src, w_att)
            return v_src - d_src, v_att - d_att

        c0 = np.linalg.solve(coarse, _dots(w_src, w_att, b_src, b_att))  # the coarse solution
        x_src, x_att = _combine(c0, w_src, w_att)
        nx_src, nx_att = _combine(c0, nw_src, nw_att)
    else:
        def project(v_src, v_att):
            return v_src, v_att
    g_src, g_att = b_src - nx_src, b_att - nx_att  # normal-equation residual
    z_src, z_att = pre.solve_sources(g_src), pre.solve_attitude(g_att)
    p_src, p_att = project(z_src, z_att)
    gz = np.sum(g_src * z_src) + np.sum(g_att * z_att)
    history = []
    value = np.inf
    for iteration in range(1, max_iterations + 1):
        q_src, q_att = system.normal_product(p_src, p_att)
        pq = np.sum(p_src * q_src) + np.sum(p_att * q_att)
        if not pq > 0:  # p = 0: the residual vanished exactly
            value = 0.0 if not (np.any(p_src) or np.any(p_att)) else value
            break
        alpha = gz / pq
        x_src += alpha * p_src
        x_att += alpha * p_att
        nx_src += alpha * q_src
        nx_att += alpha * q_att
        value = _frame_free_change(frame, alpha * p_src, pre.solvable)
        _record(history, iteration, value, _rms(system, rr, b_src, b_att, x_src, x_att, nx_src, nx_att), progress,
                max_iterations, tolerance_uas)
        if value < tolerance_uas:
            break
        g_src -= alpha * q_src
        g_att -= alpha * q_att
        z_src, z_att = pre.solve_sources(g_src), pre.solve_attitude(g_att)
        gz_new = np.sum(g_src * z_src) + np.sum(g_att * z_att)
        beta = gz_new / gz
        gz = gz_new
        d_src, d_att = project(z_src, z_att)
        p_src = d_src + beta * p_src
        p_att = d_att + beta * p_att
    return Solution(x_src, x_att, history, pre.solvable, bool(value < tolerance_uas), value)
