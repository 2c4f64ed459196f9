"""Global parameters of the solve: a few unknowns shared by all observations (AGIS's global block, Lindegren et al.
2012, A&A 538, A78, Sect. 5.3), fitted together with the sources and the attitude (docs/solver.md, section Global
parameters).

Each global parameter g has a design column c_g (M, 2): the change of every observation (uas) per unit of g. With
N = J^T W J the normal matrix of sources and attitude, b = J^T W r, K = J^T W C, G = C^T W C and h = C^T W r, the
joint normal equations [[N, K], [K^T, G]] [x; y] = [b; h] are solved by eliminating x:

    S = G - K^T N^+ K   (the Schur complement),   S y = h - K^T N^+ b,   x = N^+ b - (N^+ K) y,

where N^+ b is the solve of the sources and attitude alone and each N^+ K_g one more solve of the same system with
c_g as its right-hand side (so a study's truncations share them). The frame rotation (the null space of N) drops
out: J z = 0 for a frame rotation z, hence K^T z = 0. With an AL observation accuracy sigma_AL (the weights are
in units of sigma_AL^-2), cov(y) = sigma_AL^2 S^-1: the formal uncertainty. The same elimination with the attitude
fixed (sources only, exact 5x5 blocks) gives S_fixed; 1 - rho^2 = var_fixed / var_fitted defines rho, the
multiple correlation of the parameter with the attitude (given the sources): 0 when the attitude takes none of
its signal, 1 when the attitude could absorb it all.

A parameter is "determined" when the data separate it from the other unknowns: G_gg > 0 and S_gg / G_gg (the
fraction of its information not shared with sources and attitude) at least DETERMINED_MIN_RATIO. Otherwise no
number is reported and it is left out of the fit (y_g = 0).
"""

from dataclasses import dataclass

import numpy as np

# Smallest S_gg / G_gg of a determined global parameter: at least 5 % of its information its own, i.e. at most
# 95 % of its signal absorbable by the other unknowns. Chosen from the convergence study (docs/solver.md): with
# 877 s knots the zero-point's ratio is 0.012 (correlation with the attitude 0.994) and its value moves with the
# knot interval (-1890 uas for a missing Sun against -4670 uas at 1800 s, 0.73); far above the solver's relative
# precision (~1e-4).
DETERMINED_MIN_RATIO = 0.05


@dataclass
class GlobalElimination:
    """The eliminated global block of one system: names, columns (g, M, 2), the solves N^+ K_g and the matrices."""

    names: list
    columns: np.ndarray  # (g, M, 2) uas per unit
    solutions: list  # g Solutions of N x = K_g (sources, attitude)
    gram: np.ndarray  # G (g, g)
    schur: np.ndarray  # S (g, g), attitude fitted
    schur_fixed: np.ndarray  # S with the attitude fixed (sources eliminated only)
    rhs_columns: list  # g (K_g sources, K_g attitude) = J^T W c_g
    notes: dict  # name -> why it is not determined (absent: determined)

    @classmethod
    def of(cls, system, names, columns, solve, preconditioner, notes=None):
        """Eliminate the global `columns` (g, M, 2) of `system`; `solve(residual)` is the system's own solve
        (a core.solver Solution), `preconditioner` its BlockPreconditioner; `notes` pre-set reasons (a missing
        reference set, say)."""
        columns = np.asarray(columns, dtype=float).reshape(len(names), -1, 2)
        rhs = [system.scatter(c) for c in columns]
        solutions = [solve(c) for c in columns]
        g = len(names)
        gram, schur, fixed = np.zeros((g, g)), np.zeros((g, g)), np.zeros((g, g))
        for i in range(g):
            for j in range(g):
                gram[i, j] = np.sum(columns[i] * columns[j] * system.row_weights)
                schur[i, j] = gram[i, j] - (np.sum(rhs[i][0] * solutions[j].source_uas)
                                            + np.sum(rhs[i][1] * solutions[j].attitude_uas))
                fixed[i, j] = gram[i, j] - np.sum(rhs[i][0] * preconditioner.solve_sources(rhs[j][0]))
        schur, fixed = 0.5 * (schur + schur.T), 0.5 * (fixed + fixed.T)
        notes = dict(notes or {})
        for i, name in enumerate(names):
            if name in notes:
                continue
            if not gram[i, i] > 0:
                notes[name] = "its design column is zero: no observation depends on it"
            elif schur[i, i] < DETERMINED_MIN_RATIO * gram[i, i]:
                notes[name] = (f"degenerate: {schur[i, i] / gram[i, i]:.2e} of its information is not shared with "
                               f"the sources and the attitude (< {DETERMINED_MIN_RATIO:g})")
        return cls(list(names), columns, solutions, gram, schur, fixed, rhs, notes)

    @property
    def determined(self):
        """Indices of the determined parameters."""
        return [i for i, name in enumerate(self.names) if name not in self.notes]

    def fit(self, system, residual_uas, solution):
        """(y (g,), source_uas, attitude_uas): the global parameters (0 where not determined) and the corrected
        solution x = N^+ b - (N^+ K) y, from `solution` = N^+ b of `residual_uas` (M, 2)."""
        y = np.zeros(len(self.names))
        source, attitude = solution.source_uas.copy(), solution.attitude_uas.copy()
        idx = self.determined
        if idx:
            h = np.array([np.sum(self.columns[i] * residual_uas * system.row_weights)
                          - np.sum(self.rhs_columns[i][0] * solution.source_uas)
                          - np.sum(self.rhs_columns[i][1] * solution.attitude_uas) for i in idx])
            y[idx] = np.linalg.solve(self.schur[np.ix_(idx, idx)], h)
            for i in idx:
                source -= y[i] * self.solutions[i].source_uas
                attitude -= y[i] * self.solutions[i].attitude_uas
        return y, source, attitude

    def report(self, y, sigma_al_uas, scale=None):
        """{name: {"value", "sigma", "correlation_with_attitude", "correlations", "determined", ...}} for fitted
        values y; `scale` {name: (offset, factor)} maps a fitted unknown to the reported value (value = offset +
        factor y, sigma = factor sigma_y). Undetermined parameters: value and sigma null, with the note."""
        scale = scale or {}
        out = {}
        idx = self.determined
        cov = np.linalg.inv(self.schur[np.ix_(idx, idx)]) * sigma_al_uas**2 if idx else np.zeros((0, 0))
        cov_fixed = np.linalg.inv(self.schur_fixed[np.ix_(idx, idx)]) * sigma_al_uas**2 if idx else cov
        for i, name in enumerate(self.names):
            if name in self.notes:
                out[name] = {"value": None, "sigma": None, "correlation_with_attitude": None, "determined": False,
                             "note": self.notes[name], "sigma_al_uas": float(sigma_al_uas)}
                continue
            k = idx.index(i)
            offset, factor = scale.get(name, (0.0, 1.0))
            sigma = float(np.sqrt(cov[k, k]))
            rho2 = 1.0 - cov_fixed[k, k] / cov[k, k]
            out[name] = {
                "value": float(offset + factor * y[i]), "sigma": float(abs(factor) * sigma),
                "correlation_with_attitude": float(np.sqrt(min(max(rho2, 0.0), 1.0))), "determined": True,
                "information_ratio": float(self.schur[i, i] / self.gram[i, i]),
                "correlations": {other: float(cov[k, idx.index(j)] / np.sqrt(cov[k, k] * cov[idx.index(j),
                                                                                         idx.index(j)]))
                                 for j, other in enumerate(self.names) if j != i and j in idx},
                "sigma_al_uas": float(sigma_al_uas),
            }
        return out
