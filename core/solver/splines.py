"""Uniform cubic B-splines (order 4) for the small-angle attitude corrections theta(t) = sum_n c_n B_n(t)."""

from dataclasses import dataclass

import numpy as np

from core.constants import SECONDS_PER_DAY


@dataclass(frozen=True)
class AttitudeSplines:
    """Cubic B-spline basis with uniform knots every `knot_seconds` over [t_start_jd, t_end_jd]."""

    t_start_jd: float
    t_end_jd: float
    knot_seconds: float

    @property
    def n_intervals(self):
        return max(int(np.ceil((self.t_end_jd - self.t_start_jd) * SECONDS_PER_DAY / self.knot_seconds)), 1)

    @property
    def n_coefficients(self):
        """Number of spline coefficients per axis (intervals + 3)."""
        return self.n_intervals + 3

    def basis(self, t_jd):
        """(first, weights): each time touches coefficients first..first+3 with weights (M, 4) summing to 1."""
        u = (np.asarray(t_jd, dtype=float) - self.t_start_jd) * SECONDS_PER_DAY / self.knot_seconds
        first = np.clip(np.floor(u), 0, self.n_intervals - 1).astype(np.int32)
        s = u - first
        s2, s3 = s * s, s * s * s
        weights = np.stack([(1 - s) ** 3, 3 * s3 - 6 * s2 + 4, -3 * s3 + 3 * s2 + 3 * s + 1, s3], axis=-1) / 6.0
        return first, weights

    def evaluate(self, coefficients, t_jd):
        """theta(t) (M, 3) for coefficients (n_coefficients, 3)."""
        first, weights = self.basis(t_jd)
        return sum(weights[:, j, None] * coefficients[first + j] for j in range(4))
