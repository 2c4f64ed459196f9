"""The convergence study (`gaiarel study --knots K1,K2 --primaries P1,P2`, docs/solver.md, section Convergence
study): the same study refitted for every attitude knot interval and number of primary sources, to tell which
numbers are results (stable against those solver settings) and which are not.

Output folder: one study folder per setting (`knots-<s>-primaries-<n>/`, the layout of core.experiment.study),
convergence.json (the config, the settings and one row per truncation and setting) and convergence.csv.
"""

import csv
import json
import time
from pathlib import Path

from core.experiment.config import StudyConfig
from core.experiment.pipeline import no_progress
from core.experiment.study import run_study

# The E%(kappa) columns of the convergence table (uas).
TABLE_KAPPA = (0.1, 1.0, 3.0)


def setting_label(knot_seconds, primary_sources):
    """Folder name of one setting."""
    knots = "auto" if knot_seconds is None else f"{knot_seconds:g}"
    return f"knots-{knots}-primaries-{primary_sources}"


def convergence_row(study_row, kappa, knot_seconds, primary_sources, n_sources):
    """One row of the convergence table from a study.json row."""
    columns = [kappa.index(k) for k in TABLE_KAPPA]
    fitted = study_row.get("global_parameters", {})
    zero_point, gamma = fitted.get("parallax_zero_point_uas", {}), fitted.get("ppn_gamma", {})
    return {"label": study_row["label"], "knot_seconds": knot_seconds,
            "primary_sources": min(primary_sources, n_sources), "kappa": list(TABLE_KAPPA),
            "E_percent": [study_row["E_percent"][i] for i in columns],
            "E_percent_ci95": [study_row["E_percent_ci95"][i] for i in columns],
            "max_abs_error": study_row["max_abs_error"],
            "parallax_zero_point_uas": study_row["parallax_zero_point_uas"],
            "fitted_zero_point_uas": zero_point.get("value"), "fitted_zero_point_sigma_uas": zero_point.get("sigma"),
            "zero_point_correlation_with_attitude": zero_point.get("correlation_with_attitude"),
            "ppn_gamma": gamma.get("value"), "ppn_gamma_sigma": gamma.get("sigma"),
            "converged": study_row["converged"]}


def run_convergence(config: StudyConfig, knots, primaries, out_dir, progress=None):
    """Run the study for every (knot interval s or None = automatic, number of primaries) and write the
    convergence folder; returns the convergence.json document."""
    progress = progress or no_progress
    started = time.perf_counter()
    out_dir = Path(out_dir)
    rows, settings = [], []
    for knot_seconds in knots:
        for primary_sources in primaries:
            setting = StudyConfig.model_validate({**config.model_dump(mode="json"), "knot_seconds": knot_seconds,
                                                  "primary_sources": primary_sources})
            tick = time.perf_counter()
            study = run_study(setting, out_dir / setting_label(knot_seconds, primary_sources), progress)
            used = study["knot_seconds"]
            settings.append({"knot_seconds": used, "primary_sources": min(primary_sources, study["n_sources"]),
                             "folder": setting_label(knot_seconds, primary_sources),
                             "seconds": round(time.perf_counter() - tick, 1)})
            rows += [convergence_row(row, study["kappa"], used, primary_sources, study["n_sources"])
                     for row in study["rows"]]
    document = {"config": config.model_dump(mode="json"), "settings": settings, "rows": rows,
                "timings_s": {"total": round(time.perf_counter() - started, 1)}}
    (out_dir / "convergence.json").write_text(json.dumps(document, indent=1))
    with open(out_dir / "convergence.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        keys = [k for k in rows[0] if k not in ("kappa", "E_percent", "E_percent_ci95")] if rows else []
        writer.writerow(keys[:3] + [f"E_percent_{k:g}" for k in TABLE_KAPPA]
                        + [f"E_percent_{k:g}_ci95_{end}" for k in TABLE_KAPPA for end in ("lo", "hi")] + keys[3:])
        for row in rows:
            writer.writerow([row[k] for k in keys[:3]] + row["E_percent"]
                            + [v for pair in row["E_percent_ci95"] for v in pair] + [row[k] for k in keys[3:]])
    return document
