"""The names the whole product shares, in one light module (no numerics imported): the effects a model can
leave out, the built-in catalogues, the five astrometric parameters of the errors, the stages of a run, and the
block size of the vectorised (numpy) passes."""

# The bodies of the default (FULL) model, in the order used everywhere.
DEFAULT_BODIES = (
    "sun", "mercury", "venus", "earth", "moon", "mars", "jupiter", "saturn", "uranus", "neptune",
)

# The minor bodies shipped as deflectors (core/physics/data/minor_bodies.json holds exactly these, in this order).
MINOR_BODY_NAMES = ("ceres", "pallas", "hygiea")
# The nearby stars shipped as static microlenses (core/physics/data/star_lenses.json holds exactly these).
STAR_LENS_NAMES = ("alpha-cen",)
# Bodies outside the FULL model that a run can add to its generating model by naming them as missing.
ADDABLE_BODIES = MINOR_BODY_NAMES + STAR_LENS_NAMES

# Effects that can be left out of the fitting (truncated) model: the ten monopoles, then the switches.
EFFECTS = DEFAULT_BODIES + ("quadrupoles", "relativistic-aberration")
# What a run can leave out of its fitting model: the effects of FULL and the addable bodies (present in the
# generating model only).
TRUNCATABLE = EFFECTS + ADDABLE_BODIES
# Built-in catalogues (a file path is accepted too).
CATALOG_NAMES = ("gaia-bright", "uniform")
# Error columns in uas and uas/yr, in this order everywhere (stats.json, errors.fits, maps).
PARAMETERS = ("ra_cosdec_uas", "dec_uas", "parallax_uas", "pmra_uas_yr", "pmdec_uas_yr")
# The stages a run reports to progress(stage, fraction), in order.
STAGES = ("catalogue", "transits", "synthesis", "solve", "secondaries", "statistics", "write")
# Rows per block of the vectorised numpy passes over observations (GREM model, observation partials, the
# analytic normal equations): a few hundred MB of temporaries at most.
CHUNK_ROWS = 1 << 18
