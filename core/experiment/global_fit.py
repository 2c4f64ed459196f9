"""The global parameters of a run (docs/solver.md, section Global parameters): which ones are fitted, the reference
sources that anchor the parallax zero-point, the design columns from the primaries' observations, and the
stats.json block `global_parameters`.

* parallax_zero_point: a global offset varpi_0 added to every parallax in the observation model. It is exactly
  degenerate with the parallaxes themselves unless some sources have a known parallax: a random
  `reference_fraction` of the primaries are such references (quasar-like; their parallax is fixed to the truth,
  i.e. their parallax partials are set to zero with a unit prior on the correction), and the column of varpi_0
  is their parallax partials. Every other source's fitted parallax then contains varpi_0, which the statistics
  subtract (docs/statistics.md, section Parallax zero-point).
* ppn_gamma: every light deflection scales with (1 + gamma) / 2, so d(observation)/d gamma = half the
  deflection, taken as the generating model (FULL) minus the same model without deflectors (one more model of
  the synthesis pass). The reported value is gamma = 1 + the fitted change.
"""

import numpy as np

from core.physics.grem import RelativityModel

# stats.json names of the global parameters (config names -> keys of "global_parameters").
REPORT_NAMES = {"parallax_zero_point": "parallax_zero_point_uas", "ppn_gamma": "ppn_gamma"}
# value = offset + factor * fitted unknown
REPORT_SCALE = {"ppn_gamma": (1.0, 1.0)}


def fits_globals(config):
    """Whether a run fits its global parameters: linear mode with the attitude fitted, some requested."""
    return bool(config.global_parameters) and config.mode == "linear" and not config.fix_attitude


def global_models(config):
    """The models the global columns need beyond the truncations: FULL without deflectors for ppn_gamma."""
    return [RelativityModel()] if fits_globals(config) and "ppn_gamma" in config.global_parameters else []


def reference_sources(config, primary):
    """The reference sources (global indices) among the primaries: a random reference_fraction (seed + 3)."""
    if not fits_globals(config) or "parallax_zero_point" not in config.global_parameters or not len(primary):
        return np.zeros(0, dtype=np.int64)
    chosen = np.random.default_rng(config.seed + 3).random(len(primary)) < config.reference_fraction
    return np.asarray(primary)[chosen]


def global_columns(config, reference, obs):
    """(names, columns (g, M, 2) uas per unit, source prior (n, 5) or None, notes) of the primaries' observations
    `obs` (core.experiment.pipeline.Observations); the reference sources' parallax partials in obs are zeroed
    (their parallax is known) and the prior keeps their correction at zero."""
    names, columns, notes, prior = [], [], {}, None
    src = obs.transits.source_index
    if "parallax_zero_point" in config.global_parameters:
        is_reference = np.isin(obs.index, reference)
        rows = is_reference[src]
        columns.append(obs.source_partials[:, :, 2] * rows[:, None])
        obs.source_partials[rows, :, 2] = 0.0
        prior = np.zeros((len(obs.index), 5))
        prior[is_reference, 2] = 1.0
        names.append("parallax_zero_point")
        if not is_reference.any():
            notes["parallax_zero_point"] = ("no reference sources (reference_fraction of the primaries): without a "
                                            "known parallax the zero-point is exactly degenerate with the parallaxes")
    if "ppn_gamma" in config.global_parameters:
        columns.append(0.5 * obs.angles[-1])
        names.append("ppn_gamma")
    return names, np.stack(columns), prior, notes


def not_fitted(config, reason):
    """The global_parameters block of a run that requested them but could not fit them (say why)."""
    return {REPORT_NAMES[name]: {"value": None, "sigma": None, "correlation_with_attitude": None, "determined": False,
                                 "note": reason, "sigma_al_uas": config.sigma_al_uas}
            for name in config.global_parameters}


def report(elimination, y, config, n_reference):
    """The stats.json block of one truncation's fitted global parameters."""
    raw = elimination.report(y, config.sigma_al_uas, REPORT_SCALE)
    out = {REPORT_NAMES[name]: entry for name, entry in raw.items()}
    if "parallax_zero_point_uas" in out:
        out["parallax_zero_point_uas"]["n_reference_sources"] = int(n_reference)
    return out


def fitted_zero_point_uas(block):
    """The determined fitted parallax zero-point of a global_parameters block, else None."""
    entry = (block or {}).get("parallax_zero_point_uas")
    return entry["value"] if entry and entry["determined"] else None
