"""AGIS-lite iterations on the linear system of core.solver.normal_equations: simple (block Gauss-Seidel)
iteration and preconditioned conjugate gradients, both from x = 0, and the frame (orientation + spin) fit.

Units: residuals and unknowns in uas (uas/yr for proper motions; attitude coefficients in uas).
"""

from dataclasses import dataclass, field

import numpy as np

from core.grem import normal_triad
from core.solver.normal_equations import BlockPreconditioner


@dataclass
class Solution:
    source_uas: np.ndarray  # (n_sources, 5)
    attitude_uas: np.ndarray  # (n_coefficients, 3)
    convergence: list = field(default_factory=list)  # dicts: iteration, max_update_uas, rms_residual_uas
    solvable: np.ndarray = None  # bool (n_sources,): enough observations for a 5-parameter solution


def _rms(system, e):
    return float(np.sqrt(np.sum(e * e * system.row_weights) / max(e.shape[0], 1)))


def _record(history, iteration, update, system, e, progress, max_iterations):
    history.append({"iteration": iteration, "max_update_uas": float(update), "rms_residual_uas": _rms(system, e)})
    if progress:
        progress(min(iteration / max_iterations, 1.0))


def solve_simple_iteration(system, residual_uas, max_iterations=200, tolerance_uas=1e-4, progress=None,
                           preconditioner=None):
    """Alternate exact source and attitude block solves until the largest update is below the tolerance."""
    pre = preconditioner or BlockPreconditioner(system)
    x_src = np.zeros((system.n_sources, 5))
    x_att = np.zeros((system.n_coefficients, 3))
    history = []
    for iteration in range(1, max_iterations + 1):
        new_src = pre.solve_sources(system.scatter_sources(residual_uas - system.apply_attitude(x_att)))
        new_att = x_att
        if system.fit_attitude:
            new_att = pre.solve_attitude(system.scatter_attitude(residual_uas - system.apply_sources(new_src)))
        update = max(np.abs(new_src - x_src).max(initial=0.0), np.abs(new_att - x_att).max(initial=0.0))
        x_src, x_att = new_src, new_att
        e = residual_uas - system.apply(x_src, x_att)
        _record(history, iteration, update, system, e, progress, max_iterations)
        if update < tolerance_uas or not system.fit_attitude:
            break
    return Solution(x_src, x_att, history, pre.solvable)


def solve_pcg(system, residual_uas, max_iterations=200, tolerance_uas=1e-4, progress=None, preconditioner=None):
    """Conjugate gradients on J^T W J x = J^T W r with the block-diagonal preconditioner."""
    pre = preconditioner or BlockPreconditioner(system)
    if not system.fit_attitude:
        return solve_simple_iteration(system, residual_uas, 1, tolerance_uas, progress, pre)
    x_src = np.zeros((system.n_sources, 5))
    x_att = np.zeros((system.n_coefficients, 3))
    e = residual_uas.copy()  # observation residual r - J x
    g_src, g_att = system.scatter(e)  # normal-equation residual
    z_src, z_att = pre.solve_sources(g_src), pre.solve_attitude(g_att)
    p_src, p_att = z_src.copy(), z_att.copy()
    gz = np.sum(g_src * z_src) + np.sum(g_att * z_att)
    history = []
    for iteration in range(1, max_iterations + 1):
        jp = system.apply(p_src, p_att)
        q_src, q_att = system.scatter(jp)
        pq = np.sum(p_src * q_src) + np.sum(p_att * q_att)
        if pq <= 0:
            break
        alpha = gz / pq
        x_src += alpha * p_src
        x_att += alpha * p_att
        e -= alpha * jp
        update = abs(alpha) * max(np.abs(p_src).max(initial=0.0), np.abs(p_att).max(initial=0.0))
        _record(history, iteration, update, system, e, progress, max_iterations)
        if update < tolerance_uas:
            break
        g_src -= alpha * q_src
        g_att -= alpha * q_att
        z_src, z_att = pre.solve_sources(g_src), pre.solve_attitude(g_att)
        gz_new = np.sum(g_src * z_src) + np.sum(g_att * z_att)
        beta = gz_new / gz
        gz = gz_new
        p_src = z_src + beta * p_src
        p_att = z_att + beta * p_att
    return Solution(x_src, x_att, history, pre.solvable)


def frame_rotation_design(ra_rad, dec_rad):
    """Partials of (alpha*, delta) of sources with respect to a frame rotation vector, (N, 2, 3).

    A rotation eps moves u by eps x u: d alpha* = eps . e_delta, d delta = -eps . e_alpha; a spin omega acts the
    same way on the proper motions.
    """
    e_alpha, e_delta, _ = normal_triad(ra_rad, dec_rad)
    return np.stack([e_delta, -e_alpha], axis=1)


def fit_frame(ra_rad, dec_rad, errors_uas, weights=None):
    """Least-squares orientation eps (uas) and spin omega (uas/yr) of errors (N, 5); returns (eps, omega, cleaned)."""
    design = frame_rotation_design(ra_rad, dec_rad)  # (N, 2, 3)
    w = np.ones(len(ra_rad)) if weights is None else weights
    normal = np.einsum("n,nri,nrj->ij", w, design, design)
    eps = np.linalg.solve(normal, np.einsum("n,nri,nr->i", w, design, errors_uas[:, 0:2]))
    omega = np.linalg.solve(normal, np.einsum("n,nri,nr->i", w, design, errors_uas[:, 3:5]))
    cleaned = errors_uas.copy()
    cleaned[:, 0:2] -= design @ eps
    cleaned[:, 3:5] -= design @ omega
    return eps, omega, cleaned
