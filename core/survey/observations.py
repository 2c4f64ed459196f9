"""The astrometric parameters of the sources, and the occultation test of their transits.

The observations themselves (field angles under one or more relativity models, occultation flags and the
design partials, in one compiled pass) are made by core.survey.synthesis.
"""

from dataclasses import dataclass

import numpy as np

from core.physics.constants import UAS
from core.physics.grem import coordinate_direction
from core.vocabulary import CHUNK_ROWS


@dataclass
class SourceParameters:
    """Astrometric parameters of N sources at `epoch_jd`: ra, dec (rad), parallax (mas), mu_alpha*, mu_delta
    (mas/yr)."""

    ra_rad: np.ndarray
    dec_rad: np.ndarray
    parallax_mas: np.ndarray
    pmra_mas_yr: np.ndarray
    pmdec_mas_yr: np.ndarray
    epoch_jd: float

    def corrected(self, delta_uas):
        """New parameters with corrections (N, 5) in uas / uas/yr (alpha* correction = d alpha cos delta)."""
        d = np.asarray(delta_uas, dtype=float)
        return SourceParameters(
            self.ra_rad + d[:, 0] * UAS / np.cos(self.dec_rad), self.dec_rad + d[:, 1] * UAS,
            self.parallax_mas + d[:, 2] * 1e-3, self.pmra_mas_yr + d[:, 3] * 1e-3,
            self.pmdec_mas_yr + d[:, 4] * 1e-3, self.epoch_jd)

    def take(self, index):
        """The five parameter arrays at `index` (ra, dec, parallax, pmra, pmdec)."""
        return (self.ra_rad[index], self.dec_rad[index], self.parallax_mas[index], self.pmra_mas_yr[index],
                self.pmdec_mas_yr[index])

    def subset(self, index):
        """The parameters of the sources at `index`, same epoch."""
        return SourceParameters(*self.take(index), self.epoch_jd)


def occulted_transits(params, transits, model, observer):
    """True for transits whose ray passes behind the disc of a body of `model` (unobservable)."""
    mask = np.zeros(len(transits), dtype=bool)
    for lo in range(0, len(transits), CHUNK_ROWS):
        sl = slice(lo, min(lo + CHUNK_ROWS, len(transits)))
        t = transits.t_jd[sl]
        x_obs, _ = observer.state(t)
        k = coordinate_direction(*params.take(transits.source_index[sl]), params.epoch_jd, t, x_obs)
        mask[sl] = model.occulted(k, t, x_obs)
    return mask
