"""Which bodies must a relativity model contain? The deflector selection of `gaiarel select` (docs/selection.md).

For a required accuracy E (uas, uas/yr) and an allowed fraction F of sources, the selection finds a small set of
candidate bodies that the fitting model must contain so that at most F of the sources have an error >= E in
at least one of the five parameters, the error being the one the bodies left out cause together.

Every candidate's error comes from the analytic model (core.experiment.analytic: one least-squares fit per
source of its AL deflection signal, no attitude) on one catalogue and one set of transits of the scenario's
scanning law; transits occulted by any candidate are dropped for all, so the design matrix is the same for
every body and the errors of a set of bodies left out are the sums of theirs (the fit is linear in the signal).
The global parallax zero-point is removed as in stats.json. Then

* ranking: the candidates by E%(E) alone (largest first);
* selection: greedy, starting from every candidate left out, the body whose inclusion lowers E%(E) of the
  rest most is added until E%(E) <= 100 F; then every smaller subset is tried (up to MAX_SUBSETS_TRIED), which
  finds a smaller set or proves the greedy one minimal (`minimal_proven`);
* confirmation: each borderline candidate (E%(E) alone within a factor `borderline_factor` of 100 F) is
  refitted with core.experiment.pipeline (the scenario's period and scanning law) at `confirm_sources` sources,
  left out of the fitting model (a body outside FULL: added to the generating one), and the analytic E%(E) at
  the same n is set beside it.
"""

import itertools
import tempfile
import time
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from core.experiment.analytic import analytic_errors
from core.experiment.config import OBSERVER_DESCRIPTION, RunConfig, UserBody
from core.experiment.pipeline import no_progress, run_pipeline
from core.experiment.scenarios import PRESET_NAMES, PRESETS
from core.physics.deflectors import NAMED_BODIES, named_deflectors
from core.physics.ephemeris import default_ephemeris
from core.physics.grem import RelativityModel
from core.physics.observer import DEFAULT_OBSERVER, OBSERVERS, gaia_observer
from core.products.runfolder import read_errors
from core.products.stats import PARALLAX_COLUMN, e_percent, parallax_zero_point_rule, parallax_zero_point_uas
from core.survey.catalog import load_catalog
from core.survey.observations import occulted_transits
from core.survey.transits import find_transits
from core.vocabulary import PARAMETERS

CANDIDATE_NAMES = NAMED_BODIES
# At most this many subsets are tried to prove that the greedy set is minimal.
MAX_SUBSETS_TRIED = 2000
# Static range of the required accuracy (the CLI and the API validate through these models).
ACCURACY_UAS_RANGE = (1e-6, 1e6)


class SelectionConfig(BaseModel):
    """Everything one deflector selection needs; defaults are the CLI's."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    accuracy_uas: float = Field(ge=ACCURACY_UAS_RANGE[0], le=ACCURACY_UAS_RANGE[1], description="required accuracy "
                                "E, uas (uas/yr for proper motions), "
                                f"{ACCURACY_UAS_RANGE[0]:g}..{ACCURACY_UAS_RANGE[1]:g}")
    fraction: float = Field(gt=0, le=1, description="allowed fraction F of sources with an error >= E (0.01 = 1 %)")
    candidates: list[Literal[CANDIDATE_NAMES]] = Field(default_factory=lambda: list(CANDIDATE_NAMES),
                                                     description="candidate bodies")
    bodies: list[UserBody] = Field(default_factory=list, description="further candidates given by GM and elements "
                                   "or by an SPK kernel")
    scenario: Literal[PRESET_NAMES] = Field("nominal", description="mission scenario (core.experiment.scenarios)")
    sources: int = Field(20_000, gt=0, le=5_000_000, description="sources of the analytic model")
    catalog: str = Field("gaia-bright", min_length=1, description="'gaia-bright', 'uniform' or a file path")
    confirm_sources: int = Field(0, ge=0, le=5_000_000, description="sources of the global solve that confirms "
                                 "the borderline candidates (0: no confirmation)")
    borderline_factor: float = Field(3.0, ge=1, le=1e6, description="borderline: E%(E) within this factor of 100 F")
    seed: int = Field(0, ge=0, description="seed of the catalogue subset")
    observer: Literal[OBSERVERS] = Field(DEFAULT_OBSERVER, description=OBSERVER_DESCRIPTION)

    @field_validator("candidates", mode="before")
    @classmethod
    def _split(cls, value):
        return [v.strip() for v in value.split(",") if v.strip()] if isinstance(value, str) else value

    @model_validator(mode="after")
    def _distinct(self):
        names = list(self.candidates) + [b.name for b in self.bodies]
        if not names:
            raise ValueError("candidates: give at least one candidate body")
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"candidates: each body may be given once; repeated: {', '.join(repeated)}")
        return self


def candidate_deflectors(config, eph):
    """The Deflector of every candidate, in the order candidates then user bodies (a star: its components)."""
    out = {name: named_deflectors(eph, name) for name in config.candidates}
    out.update({body.name: (body.deflector(eph),) for body in config.bodies})
    return out


def candidate_errors(config, sources, progress=no_progress):
    """(errors: dict name -> (N, 5) uas, catalogue, solvable mask, n_observations) of every candidate alone."""
    eph = default_ephemeris()
    observer = gaia_observer(eph, config.observer)
    scenario = PRESETS[config.scenario]
    start_jd, end_jd = scenario.period_jd
    eph.check_span([start_jd, end_jd])
    catalog = load_catalog(config.catalog, n=sources, seed=config.seed)
    truth = catalog.parameters_at(0.5 * (start_jd + end_jd))
    progress("transits", 0.0)
    transits = find_transits(scenario.scanning_law(), catalog.unit_vectors(), start_jd, end_jd,
                             progress=lambda f: progress("transits", f))
    deflectors = candidate_deflectors(config, eph)
    everyone = RelativityModel(deflectors=tuple(d for group in deflectors.values() for d in group))
    seen = ~occulted_transits(truth, transits, everyone, observer)
    src, t_jd, theta = transits.source_index[seen], transits.t_jd[seen], transits.theta_rad[seen]
    errors, solvable = {}, None
    for i, (name, group) in enumerate(deflectors.items()):
        progress("solve", i / len(deflectors))
        total = 0.0
        for deflector in group:
            solution = analytic_errors(truth, src, t_jd, theta, deflector, observer)
            total = total + solution.errors_uas
            solvable = solution.solvable
        errors[name] = total
    return errors, catalog, solvable, int(src.size)


class Evaluator:
    """E%(E) of the summed errors of a set of bodies, with the global parallax zero-point removed where the
    stats rule (core.products.stats.parallax_zero_point_rule) allows it, over the solvable sources."""

    def __init__(self, errors, catalog, solvable, accuracy_uas):
        self.names = list(errors)
        self.stack = np.stack([errors[n][solvable] for n in self.names])  # (K, N, 5)
        self.remove_zero_point = parallax_zero_point_rule(catalog.ra_rad[solvable], catalog.dec_rad[solvable])[0]
        self.accuracy_uas = accuracy_uas

    def e_percent(self, names):
        """E%(E) of the bodies `names` left out together (0 for none)."""
        if not names:
            return 0.0
        total = self.stack[[self.names.index(n) for n in names]].sum(axis=0)
        if self.remove_zero_point:
            total[:, PARALLAX_COLUMN] -= parallax_zero_point_uas(total[:, PARALLAX_COLUMN])
        return float(e_percent(total, [self.accuracy_uas])[0])

    def max_abs_uas(self, name):
        return float(np.max(np.abs(self.stack[self.names.index(name)])))


def greedy_selection(evaluator, limit_percent):
    """(selected names in order of inclusion, steps [{added, E_percent_left}]) until E%(rest) <= limit."""
    left_out = list(evaluator.names)
    selected, steps = [], [{"added": None, "E_percent_left": evaluator.e_percent(left_out)}]
    while steps[-1]["E_percent_left"] > limit_percent:
        scores = {n: evaluator.e_percent([m for m in left_out if m != n]) for n in left_out}
        best = min(left_out, key=lambda n: (scores[n], -evaluator.max_abs_uas(n)))
        left_out.remove(best)
        selected.append(best)
        steps.append({"added": best, "E_percent_left": scores[best]})
    return selected, steps


def smallest_set(evaluator, greedy, limit_percent):
    """(names, proven): the first set smaller than `greedy` that suffices, trying every subset of each size in
    turn (the errors of two bodies may cancel, so every size is tried), or `greedy` itself; proven False when
    more than MAX_SUBSETS_TRIED subsets would be needed."""
    subsets = itertools.chain.from_iterable(itertools.combinations(evaluator.names, k) for k in range(len(greedy)))
    for tried, subset in enumerate(subsets):
        if tried >= MAX_SUBSETS_TRIED:
            return greedy, False
        if evaluator.e_percent([n for n in evaluator.names if n not in subset]) <= limit_percent:
            return list(subset), True
    return greedy, True


def solve_e_percent(config, body, accuracy_uas):
    """E%(E) of the global solve at config.confirm_sources with `body` (a name, or a user body) left out (frame
    and zero-point removed as in its stats.json)."""
    scenario = PRESETS[config.scenario]
    left_out = {"missing": [body]} if isinstance(body, str) else {"missing": [], "bodies": [body]}
    run = RunConfig(start=scenario.start, end=scenario.end, **scenario.law_constants(), sources=config.confirm_sources,
                    catalog=config.catalog, seed=config.seed, observer=config.observer, **left_out)
    with tempfile.TemporaryDirectory(prefix="gaiarel-select-") as folder:
        run_pipeline(run, folder)
        table = read_errors(folder)
    errors = np.stack([np.asarray(table[f"d_{p}"], dtype=float) for p in PARAMETERS], axis=-1)
    return float(e_percent(errors[np.all(np.isfinite(errors), axis=1)], [accuracy_uas])[0])


def confirm_borderline(config, borderline, limit_percent, progress=no_progress):
    """(rows {name, n_sources, analytic_E_percent, solve_E_percent, agree} for the borderline candidates, note
    when some are left unconfirmed)."""
    if not borderline:
        return [], None
    if config.confirm_sources == 0:
        return [], f"borderline, not confirmed (confirm_sources is 0): {', '.join(borderline)}"
    user_bodies = {body.name: body for body in config.bodies}
    small = config.model_copy(update={"candidates": [n for n in borderline if n not in user_bodies],
                                      "bodies": [user_bodies[n] for n in borderline if n in user_bodies]})
    errors, catalog, solvable, _ = candidate_errors(small, config.confirm_sources)
    evaluator = Evaluator(errors, catalog, solvable, config.accuracy_uas)
    rows = []
    for i, name in enumerate(borderline):
        progress("confirm", i / len(borderline))
        analytic = evaluator.e_percent([name])
        solve = solve_e_percent(config, user_bodies.get(name, name), config.accuracy_uas)
        rows.append({"name": name, "n_sources": config.confirm_sources, "analytic_E_percent": analytic,
                     "solve_E_percent": solve, "agree": (analytic > limit_percent) == (solve > limit_percent)})
    return rows, None


def run_selection(config: SelectionConfig, progress=None):
    """The selection document: ranking, selected set, steps, confirmation of the borderline candidates."""
    progress = progress or no_progress
    started = time.perf_counter()
    limit_percent = 100.0 * config.fraction
    errors, catalog, solvable, n_observations = candidate_errors(config, config.sources, progress)
    evaluator = Evaluator(errors, catalog, solvable, config.accuracy_uas)
    deflectors = candidate_deflectors(config, default_ephemeris())
    ranking = [{"name": n, "gm_km3_s2": float(sum(d.gm_km3_s2 for d in deflectors[n])),
                "E_percent": evaluator.e_percent([n]), "max_abs_error_uas": evaluator.max_abs_uas(n)}
               for n in evaluator.names]
    ranking.sort(key=lambda r: (-r["E_percent"], -r["max_abs_error_uas"]))
    low, high = limit_percent / config.borderline_factor, limit_percent * config.borderline_factor
    for row in ranking:
        row["borderline"] = bool(low <= row["E_percent"] <= high)
    greedy, steps = greedy_selection(evaluator, limit_percent)
    selected, proven = smallest_set(evaluator, greedy, limit_percent)
    confirmation, note = confirm_borderline(config, [r["name"] for r in ranking if r["borderline"]], limit_percent,
                                            progress)
    progress("done", 1.0)
    return {
        "config": config.model_dump(mode="json"),
        "scenario": PRESETS[config.scenario].model_dump(mode="json"),
        "accuracy_uas": config.accuracy_uas, "fraction": config.fraction, "limit_percent": limit_percent,
        "n_sources": int(np.count_nonzero(solvable)), "n_observations": n_observations,
        "parallax_zero_point_removed": bool(evaluator.remove_zero_point),
        "ranking": ranking, "selected": selected, "left_out": [n for n in evaluator.names if n not in selected],
        "steps": steps, "E_percent_left": evaluator.e_percent([n for n in evaluator.names if n not in selected]),
        "minimal_proven": proven, "confirmation": confirmation, "confirmation_note": note,
        "timings_s": {"total": round(time.perf_counter() - started, 3)},
    }
