"""Side-by-side comparison of two run folders (e.g. the analytic model against the global solve).

A run folder holds stats.json and errors.fits (core.products.runfolder). The comparison takes the
per-parameter median, standard deviation and max |.| of both stats.json documents, the E%(kappa) rows, and
the per-source errors of the most affected sources (largest |error| in any parameter in either run), matched
by source_id. Errors in uas and uas/yr.
"""

from pathlib import Path

import numpy as np

from core.products.runfolder import load_run
from core.vocabulary import PARAMETERS

SUMMARY_KEYS = ("median", "std", "max_abs")


def _label(stats, run_dir):
    config = stats.get("config") or {}
    return f"{config.get('model', 'solve')}:{Path(run_dir).name}"


def most_affected(errors_a, errors_b, top=10):
    """Rows (source_id, ra_deg, dec_deg, a: {parameter: error}, b: {...}) of the `top` sources with the largest
    |error| in any parameter of either table, over the sources both tables hold."""
    common, ia, ib = np.intersect1d(np.asarray(errors_a["source_id"]), np.asarray(errors_b["source_id"]),
                                    return_indices=True)
    a = np.stack([np.asarray(errors_a[f"d_{p}"], dtype=float)[ia] for p in PARAMETERS], axis=-1)
    b = np.stack([np.asarray(errors_b[f"d_{p}"], dtype=float)[ib] for p in PARAMETERS], axis=-1)
    worst = np.maximum(np.nan_to_num(np.abs(a), nan=-1.0).max(axis=1), np.nan_to_num(np.abs(b), nan=-1.0).max(axis=1))
    order = np.argsort(-worst, kind="stable")[:top]

    def values(row):
        return {p: (None if np.isnan(v) else float(v)) for p, v in zip(PARAMETERS, row, strict=True)}

    return [{"source_id": int(common[i]), "ra_deg": float(np.asarray(errors_a["ra_deg"])[ia[i]]),
             "dec_deg": float(np.asarray(errors_a["dec_deg"])[ia[i]]), "a": values(a[i]), "b": values(b[i])}
            for i in order]


def compare_runs(run_a, run_b, top=10):
    """The comparison document of two run folders: labels, n_sources, E% rows, parameter summaries, top sources."""
    if top < 1:
        raise ValueError(f"top must be at least 1, got {top}")
    (stats_a, errors_a), (stats_b, errors_b) = load_run(run_a), load_run(run_b)
    return {
        "runs": [str(run_a), str(run_b)],
        "labels": [_label(stats_a, run_a), _label(stats_b, run_b)],
        "n_sources": [stats_a.get("n_sources"), stats_b.get("n_sources")],
        "kappa": stats_a.get("kappa"),
        "E_percent": [stats_a.get("E_percent"), stats_b.get("E_percent")],
        "max_abs_error": [stats_a.get("max_abs_error"), stats_b.get("max_abs_error")],
        "parameters": {p: [{k: stats["parameters"][p][k] for k in SUMMARY_KEYS} for stats in (stats_a, stats_b)]
                       for p in PARAMETERS},
        "most_affected": most_affected(errors_a, errors_b, top),
    }


def summary_lines(stats):
    """One run's statistics as printable lines: sources, E%(kappa), max |error|, parameter summaries."""
    removed = stats.get("parallax_zero_point_removed", True)
    heading = "E% (zero-point removed)" if removed else "E% (zero-point kept)"
    lines = [f"sources {stats['n_sources']}, observations {stats['n_observations']}",
             f"{'kappa [uas]':>12}{heading:>26}{'95 % interval':>22}{'E% raw':>10}"]
    intervals = stats.get("E_percent_ci95") or [None] * len(stats["kappa"])  # runs written before the intervals
    lines += [f"{k:>12g}{e:>26.3f}{interval_text(ci):>22}{raw:>10.3f}"
              for k, e, ci, raw in zip(stats["kappa"], stats["E_percent"], intervals, stats["E_percent_raw"],
                                       strict=True)]
    where = (f" at source {stats['max_abs_error_source_id']} ({stats['max_abs_error_parameter']})"
             if "max_abs_error_source_id" in stats else "")
    lines.append(f"max |error| {stats['max_abs_error']:.4f} uas{where} (raw {stats['max_abs_error_raw']:.4f}); "
                 f"parallax zero-point {stats['parallax_zero_point_uas']:.4f} uas")
    lines += global_parameter_lines(stats.get("global_parameters", {}))
    lines.append(f"{'parameter':<16}{'median':>11}{'std':>11}{'max |.|':>11}")
    lines += [f"{name:<16}{s['median']:>11.4f}{s['std']:>11.4f}{s['max_abs']:>11.4f}"
              for name, s in stats["parameters"].items()]
    line = convergence_line(stats)
    return lines + ([line] if line else [])


def interval_text(ci):
    """'[lo, hi]' of a 95 % interval in percent ('' when the run has none)."""
    return "" if ci is None else f"[{ci[0]:.3f}, {ci[1]:.3f}]"


def global_parameter_lines(parameters):
    """One line per fitted global parameter of stats.json: value +- sigma and correlation, or 'not determined'."""
    lines = []
    for name, p in parameters.items():
        if p.get("determined"):
            lines.append(f"{name}: {p['value']:.6g} +- {p['sigma']:.3g} (formal, sigma_AL {p['sigma_al_uas']:g} uas; "
                         f"correlation with the attitude {p['correlation_with_attitude']:.4f})")
        else:
            lines.append(f"{name}: not determined ({p.get('note', '')})")
    return lines


def convergence_line(stats):
    """How the solve ended, in words ('' for runs without a solver record, e.g. the analytic model)."""
    if "converged" not in stats:
        return ""
    value, tolerance, n = stats["criterion_value_uas"], stats["tolerance_uas"], stats["iterations"]
    if stats["converged"]:
        return (f"solver converged in {n} iterations ({value:.2e} < {tolerance:.0e} uas: "
                f"{stats['convergence_criterion']})")
    return (f"WARNING: the solver did NOT converge: it stopped at {n} iterations with {value:.2e} uas > "
            f"{tolerance:.0e} uas ({stats['convergence_criterion']}); raise max_iterations or the tolerance")


def format_comparison(doc):
    """The comparison as printable lines (a table for people; --json gives the document)."""
    a, b = doc["labels"]
    lines = [f"A = {a} ({doc['n_sources'][0]} sources)   B = {b} ({doc['n_sources'][1]} sources)",
             f"{'kappa':>8}{'E% A':>10}{'E% B':>10}"]
    lines += [f"{k:>8g}{ea:>10.3f}{eb:>10.3f}" for k, ea, eb in zip(doc["kappa"], *doc["E_percent"], strict=True)]
    lines.append(f"max |error| A {doc['max_abs_error'][0]:.4f}, B {doc['max_abs_error'][1]:.4f}")
    lines.append(f"{'parameter':<14}" + "".join(f"{k + ' ' + side:>13}" for k in SUMMARY_KEYS for side in "AB"))
    for name, (sa, sb) in doc["parameters"].items():
        lines.append(f"{name:<14}" + "".join(f"{s[k]:>13.4f}" for k in SUMMARY_KEYS for s in (sa, sb)))
    lines.append(f"most affected sources (errors A / B, {', '.join(PARAMETERS)}):")
    for row in doc["most_affected"]:
        pairs = "  ".join(f"{_number(row['a'][p])}/{_number(row['b'][p])}" for p in PARAMETERS)
        lines.append(f"{row['source_id']:>20} ({row['ra_deg']:9.4f}, {row['dec_deg']:+8.4f})  {pairs}")
    return lines


def _number(value):
    return "nan" if value is None else f"{value:.3f}"
