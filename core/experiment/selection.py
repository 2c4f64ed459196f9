"""Which bodies must a relativity model contain? The deflector selection of `gaiarel select` (docs/selection.md).

For a required accuracy E (uas, uas/yr) and an allowed fraction F of sources, the selection finds a small set of
candidate bodies that the fitting model must contain so that at most F of the sources have an error >= E in
at least one of the five parameters, the error being the one the bodies left out cause together.

Every candidate's error comes from the analytic model (core.experiment.analytic: one least-squares fit per
source of its AL deflection signal, no attitude) on one catalogue and one set of transits of the scenario's
scanning law; transits occulted by any candidate are dropped for all, so the design matrix is the same for
every body and the errors of a set of bodies left out are the sums of theirs (the fit is linear in the signal).
The global parallax zero-point is removed as in stats.json. Then

Every E% is a binomial proportion with its Wilson 95 % interval (core.products.stats.wilson_interval), and one
convention holds throughout (`zero_point`: the global parallax zero-point "removed", the default, or "kept"):

* ranking: the candidates by E%(E) alone (largest first), each with its interval and its max |error|;
  borderline: 100 F inside the interval (or, with `borderline_factor` > 1, E%(E) within that factor of 100 F);
* selection: greedy, starting from every candidate left out, the body whose inclusion lowers E%(E) of the
  rest most is added until E%(E) <= 100 F; then every smaller subset is tried (up to MAX_SUBSETS_TRIED), which
  finds a smaller set or proves the greedy one minimal (`minimal_proven`);
* confirmation (`confirm_sources` > 0): the whole set left out is refitted at once with core.experiment.pipeline
  (the scenario's period and scanning law; bodies outside FULL added to the generating model). Where the solve
  disagrees (its E%(E) of the rest above 100 F), the left-out body of largest analytic E% is added and the rest
  solved again; where it agrees, a selected borderline body is tried out of the model (kept out when the solve
  still agrees); at most MAX_CONFIRM_SOLVES solves. The selection follows the solve (`changed_by_confirmation`);
* support: how many sources the answer rests on and the interval of E%(rest) against 100 F (`confident` when
  the whole interval lies below it).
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
from core.products.stats import (
    PARALLAX_COLUMN,
    e_percent,
    max_abs_error_at,
    parallax_zero_point_rule,
    parallax_zero_point_uas,
    percent_ci95,
)
from core.survey.catalog import load_catalog
from core.survey.observations import occulted_transits
from core.survey.transits import find_transits
from core.vocabulary import PARAMETERS

CANDIDATE_NAMES = NAMED_BODIES
# At most this many subsets are tried to prove that the greedy set is minimal.
MAX_SUBSETS_TRIED = 2000
# Static range of the required accuracy (the CLI and the API validate through these models).
ACCURACY_UAS_RANGE = (1e-6, 1e6)
# At most this many global solves confirm one selection.
MAX_CONFIRM_SOLVES = 4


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
    borderline_factor: float = Field(1.0, ge=1, le=1e6, description="borderline: 100 F inside the 95 % interval of "
                                     "E%(E) alone, or (factor > 1) E%(E) within this factor of 100 F")
    zero_point: Literal["removed", "kept"] = Field("removed", description="the convention of every E% and max "
                                                   "|error|: the global parallax zero-point removed (default) or kept")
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

    def __init__(self, errors, catalog, solvable, accuracy_uas, zero_point="removed"):
        self.names = list(errors)
        self.stack = np.stack([errors[n][solvable] for n in self.names])  # (K, N, 5)
        self.source_id = np.asarray(catalog.source_id)[solvable]
        self.remove_zero_point = zero_point == "removed" and parallax_zero_point_rule(catalog.ra_rad[solvable],
                                                                                      catalog.dec_rad[solvable])[0]
        self.accuracy_uas = accuracy_uas

    def errors(self, names):
        """The summed errors (N, 5) of the bodies `names` left out together, in the evaluator's convention."""
        total = self.stack[[self.names.index(n) for n in names]].sum(axis=0)
        if self.remove_zero_point:
            total[:, PARALLAX_COLUMN] -= parallax_zero_point_uas(total[:, PARALLAX_COLUMN])
        return total

    @property
    def n_sources(self):
        return self.stack.shape[1]

    def e_percent(self, names):
        """E%(E) of the bodies `names` left out together (0 for none)."""
        if not names:
            return 0.0
        return float(e_percent(self.errors(names), [self.accuracy_uas])[0])

    def e_percent_ci95(self, names):
        """Wilson 95 % interval [lo, hi] (percent) of e_percent(names)."""
        return percent_ci95([self.e_percent(names)], self.n_sources)[0]

    def max_abs_uas(self, name):
        return float(np.max(np.abs(self.errors([name]))))

    def max_abs_source_id(self, name):
        return int(self.source_id[max_abs_error_at(self.errors([name]))[0]])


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


def solve_e_percent(config, left_out):
    """(E%(E), its Wilson 95 % interval, n sources) of the global solve at config.confirm_sources with the bodies
    `left_out` (names, or user bodies) all left out together, in the config's zero-point convention (frame
    removed as in its stats.json)."""
    scenario = PRESETS[config.scenario]
    names = [body for body in left_out if isinstance(body, str)]
    bodies = [body for body in left_out if not isinstance(body, str)]
    run = RunConfig(start=scenario.start, end=scenario.end, **scenario.law_constants(), sources=config.confirm_sources,
                    catalog=config.catalog, seed=config.seed, observer=config.observer, missing=names, bodies=bodies,
                    keep_parallax_zero_point=config.zero_point == "kept")
    with tempfile.TemporaryDirectory(prefix="gaiarel-select-") as folder:
        run_pipeline(run, folder)
        table = read_errors(folder)
    errors = np.stack([np.asarray(table[f"d_{p}"], dtype=float) for p in PARAMETERS], axis=-1)
    errors = errors[np.all(np.isfinite(errors), axis=1)]
    value = float(e_percent(errors, [config.accuracy_uas])[0])
    return value, percent_ci95([value], len(errors))[0], int(len(errors))


def confirm_selection(config, evaluator, selected, borderline, limit_percent, solve=None, progress=no_progress):
    """(selected, rows, changed): the global solve of the whole set left out, which changes the selection where
    it disagrees (module docstring). `solve(left_out)` -> (E%, [lo, hi], n), default solve_e_percent; rows: one
    per solve, {name (the left-out set joined by '+'), left_out, n_sources, analytic_E_percent, solve_E_percent,
    solve_E_percent_ci95, agree, action}."""
    solve = solve or (lambda left_out: solve_e_percent(config, left_out))
    user_bodies = {body.name: body for body in config.bodies}
    selected, rows, changed, confirmed, tried_out = list(selected), [], False, False, set()
    for i in range(MAX_CONFIRM_SOLVES):
        progress("confirm", i / MAX_CONFIRM_SOLVES)
        candidate = None  # once confirmed: a selected borderline body tried out of the model
        if confirmed:
            candidate = next((n for n in reversed(selected) if n in borderline and n not in tried_out), None)
            if candidate is None:
                break
            tried_out.add(candidate)
        trial = [n for n in selected if n != candidate]
        left_out = [n for n in evaluator.names if n not in trial]
        value, interval, n = solve([user_bodies.get(name, name) for name in left_out])
        agree = value <= limit_percent
        row = {"name": "+".join(left_out) or "none", "left_out": left_out, "n_sources": n,
               "analytic_E_percent": evaluator.e_percent(left_out), "solve_E_percent": value,
               "solve_E_percent_ci95": interval, "agree": bool(agree)}
        rows.append(row)
        if candidate is not None:
            row["action"] = f"{candidate} left out too: " + ("not needed, dropped" if agree else "needed, kept")
            if agree:
                selected, changed = trial, True
        elif agree:
            confirmed = True
            row["action"] = "the solve confirms the selection"
        elif not left_out:
            row["action"] = "the solve disagrees with every candidate selected"
            break
        else:
            added = max(left_out, key=lambda name: (evaluator.e_percent([name]), name in borderline))
            selected, changed = selected + [added], True
            tried_out.add(added)  # the solve needs it: not tried out again
            row["action"] = f"the solve disagrees: {added} added"
    return selected, rows, changed


def support(evaluator, left_out, limit_percent):
    """How strongly the analytic answer holds: sources, E%(rest) with its interval, and whether the interval
    lies wholly below 100 F (confident) or straddles it."""
    value, (lo, hi) = evaluator.e_percent(left_out), evaluator.e_percent_ci95(left_out)
    confident = hi <= limit_percent
    return {"n_sources": int(evaluator.n_sources), "E_percent_left": value, "E_percent_left_ci95": [lo, hi],
            "limit_percent": limit_percent, "confident": bool(confident),
            "statement": (f"E%(rest) {value:.3g} % (95 % interval {lo:.3g}-{hi:.3g} %) from {evaluator.n_sources} "
                          f"sources: {'below' if confident else 'not clearly below'} the {limit_percent:g} % allowed"
                          + ("" if confident else "; more sources (or a confirmation) would decide it"))}


def run_selection(config: SelectionConfig, progress=None):
    """The selection document: ranking, selected set, steps, confirmation by the global solve, support."""
    progress = progress or no_progress
    started = time.perf_counter()
    limit_percent = 100.0 * config.fraction
    errors, catalog, solvable, n_observations = candidate_errors(config, config.sources, progress)
    evaluator = Evaluator(errors, catalog, solvable, config.accuracy_uas, config.zero_point)
    deflectors = candidate_deflectors(config, default_ephemeris())
    ranking = [{"name": n, "gm_km3_s2": float(sum(d.gm_km3_s2 for d in deflectors[n])),
                "E_percent": evaluator.e_percent([n]), "E_percent_ci95": evaluator.e_percent_ci95([n]),
                "max_abs_error_uas": evaluator.max_abs_uas(n),
                "max_abs_error_source_id": evaluator.max_abs_source_id(n)} for n in evaluator.names]
    ranking.sort(key=lambda r: (-r["E_percent"], -r["max_abs_error_uas"]))
    low, high = limit_percent / config.borderline_factor, limit_percent * config.borderline_factor
    for row in ranking:
        inside = row["E_percent_ci95"][0] <= limit_percent <= row["E_percent_ci95"][1]
        row["borderline"] = bool(inside or (config.borderline_factor > 1 and low <= row["E_percent"] <= high))
    greedy, steps = greedy_selection(evaluator, limit_percent)
    selected, proven = smallest_set(evaluator, greedy, limit_percent)
    borderline = [r["name"] for r in ranking if r["borderline"]]
    confirmation, changed, note = [], False, None
    if config.confirm_sources:
        selected, confirmation, changed = confirm_selection(config, evaluator, selected, borderline, limit_percent,
                                                            progress=progress)
    elif borderline:
        note = f"borderline, not confirmed (confirm_sources is 0): {', '.join(borderline)}"
    left_out = [n for n in evaluator.names if n not in selected]
    progress("done", 1.0)
    return {
        "config": config.model_dump(mode="json"),
        "scenario": PRESETS[config.scenario].model_dump(mode="json"),
        "accuracy_uas": config.accuracy_uas, "fraction": config.fraction, "limit_percent": limit_percent,
        "n_sources": int(np.count_nonzero(solvable)), "n_observations": n_observations,
        "parallax_zero_point_removed": bool(evaluator.remove_zero_point), "zero_point": config.zero_point,
        "ranking": ranking, "selected": selected, "left_out": left_out,
        "steps": steps, "E_percent_left": evaluator.e_percent(left_out),
        "E_percent_left_ci95": evaluator.e_percent_ci95(left_out),
        "minimal_proven": proven and not changed, "confirmation": confirmation, "confirmation_note": note,
        "changed_by_confirmation": changed, "support": support(evaluator, left_out, limit_percent),
        "timings_s": {"total": round(time.perf_counter() - started, 3)},
    }
