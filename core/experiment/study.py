"""The study: which parts of the relativity model matter. One catalogue, one set of transits, one synthesis pass
that evaluates the FULL model and every truncation together, and one linear refit per truncation.

Output folder: one run folder per truncation (named by its label, the same layout and stats.json as
`gaiarel solve` writes for that truncation alone), study.json (the E%(kappa) table with max |error|, the
parallax zero-point and the raw E%, the config and the timings) and study.csv (the same table).
"""

import csv
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from core.experiment import global_fit
from core.experiment.config import StudyConfig
from core.experiment.pipeline import StageClock, fitting_model, generating_model, no_progress, prepare, refit_linear
from core.physics.ephemeris import default_ephemeris
from core.physics.grem import RelativityModel
from core.products.runfolder import write_run
from core.survey.synthesis import ModelSet
from core.vocabulary import ADDABLE_BODIES


def study_models(config: StudyConfig, eph):
    """(models, signs): models[0] is FULL; truncation j is signs[j] * (model 0 - model j + 1), i.e. FULL less
    its effects, or, for a row that adds bodies to the generating model (an extra deflector, a user body, a
    shipped minor body or star lens), (FULL + bodies) - FULL. Each row is then bit for bit the difference a
    separate solve of its RunConfig takes."""
    full = RelativityModel.full(eph)
    models, signs = [full], []
    for truncation in config.truncations():
        run_config = config.run_config(truncation)
        if truncation.extra_deflectors or truncation.bodies or set(truncation.missing) & set(ADDABLE_BODIES):
            models.append(generating_model(run_config, eph))
            signs.append(-1.0)
        else:
            models.append(fitting_model(run_config, eph))
            signs.append(1.0)
    return models, signs


def run_study(config: StudyConfig, out_dir, progress=None, cluster=None):
    """Run the study and write its folder; returns the study.json document. `cluster`: None (in this process)
    or a Dask cluster handle (core.experiment.cluster), as for run_pipeline."""
    progress = progress or no_progress
    start = time.perf_counter()
    clock = StageClock()
    out_dir = Path(out_dir)
    eph = default_ephemeris()
    setup = prepare(config.run_config(), progress)
    models, signs = study_models(config, eph)
    models += global_fit.global_models(config)  # beyond the truncations: not refitted
    setup = replace(setup, models=ModelSet.of(models, setup.start_jd, setup.end_jd, eph))
    clock.lap("catalogue")
    refits = refit_linear(setup, signs, progress, clock, cluster)
    progress("statistics", 0.0)
    rows = []
    shared = {**clock.timings, "total": round(time.perf_counter() - start, 3)}
    for j, truncation in enumerate(config.truncations()):
        label = truncation.label
        run_config = config.run_config(truncation)
        block = refits.global_parameters[j] if refits.global_parameters else None
        doc = write_run(out_dir / label, setup.catalog, refits.errors_uas[j], refits.solvable, refits.n_obs,
                        keep_parallax_zero_point=config.keep_parallax_zero_point,
                        fitted_zero_point_uas=global_fit.fitted_zero_point_uas(block), extra={
                            **({"global_parameters": block} if block else {}),
                            "config": run_config.model_dump(mode="json"), "study": label,
                            "n_observations": refits.n_observations, "n_primary_sources": int(len(setup.primary)),
                            **refits.convergence(j, config.tolerance_uas), "knot_seconds": refits.knot_seconds,
                            "n_occulted_transits": refits.n_occulted, "timings_s": dict(shared)})
        rows.append({"label": label, "missing": list(truncation.missing),
                     "extra_deflectors": [e.to_dict() for e in truncation.extra_deflectors],
                     "bodies": [body.model_dump(mode="json") for body in truncation.bodies],
                     **{key: doc[key] for key in ROW_STATISTICS}, **row_globals(doc),
                     "converged": doc["converged"], "iterations": doc["iterations"], "run": label})
        progress("write", (j + 1) / len(signs))
    clock.lap("statistics")
    document = {"config": config.model_dump(mode="json"), "kappa": doc["kappa"] if rows else [],
                "n_sources": int(np.count_nonzero(refits.solvable)), "n_observations": refits.n_observations,
                "knot_seconds": refits.knot_seconds,
                "rows": rows, "timings_s": {**clock.timings, "total": round(time.perf_counter() - start, 3)}}
    (out_dir / "study.json").write_text(json.dumps(document, indent=1))
    write_table_csv(out_dir / "study.csv", document)
    progress("done", 1.0)
    return document


# The statistics of a truncation's stats.json that its study.json row repeats (docs/statistics.md).
ROW_STATISTICS = ("E_percent", "E_percent_ci95", "max_abs_error", "max_abs_error_source_id", "max_abs_error_parameter",
                  "parallax_zero_point_uas", "E_percent_raw", "E_percent_raw_ci95")


def row_globals(doc):
    """The fitted global parameters of a truncation's stats.json (none: an empty dict)."""
    return {"global_parameters": doc["global_parameters"]} if "global_parameters" in doc else {}


def write_table_csv(path, document):
    """study.csv: one row per truncation, E% per kappa as columns."""
    kappa = document["kappa"]
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["label", "missing", *(f"E_percent_{k:g}" for k in kappa),
                         *(f"E_percent_{k:g}_ci95_{end}" for k in kappa for end in ("lo", "hi")), "max_abs_error_uas",
                         "max_abs_error_source_id", "max_abs_error_parameter", "parallax_zero_point_uas",
                         *(f"E_percent_raw_{k:g}" for k in kappa), "converged", "iterations"])
        for row in document["rows"]:
            writer.writerow([row["label"], "+".join(row["missing"]), *row["E_percent"],
                             *(v for pair in row["E_percent_ci95"] for v in pair), row["max_abs_error"],
                             row["max_abs_error_source_id"], row["max_abs_error_parameter"],
                             row["parallax_zero_point_uas"], *row["E_percent_raw"], row["converged"],
                             row["iterations"]])
