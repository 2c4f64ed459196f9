"""`gaiarel reproduce RUN`: recompute a shipped (or any) run folder from the config its stats.json records and
compare the result with what the folder holds.

The run is computed afresh into a scratch folder (`core.experiment.pipeline.run_pipeline`, or
`core.experiment.analytic.run_analytic` for an analytic run) and compared quantity by quantity:

- E%(kappa) and the raw E%(kappa), in percentage points, to E_PERCENT_TOLERANCE_POINTS (1e-4 points: one source
  in 1e6 crossing a threshold);
- the five HEALPix maps, to MAP_TOLERANCE_UAS (the solver's convergence floor, 1e-4 uas) or, where the folder's
  map is float32 as shipped maps are, to half a float32 spacing of the value if that is larger (1.2e-4 uas at
  2000 uas), with the same pixels seen;
- the per-source errors of every source the folder holds (the shipped runs hold the most affected ones), matched
  by source_id, to MAP_TOLERANCE_UAS (float32 columns as the maps).

A run made on another machine, CPU or build agrees within these bounds: every difference between machines is
float64 rounding, below the solver's floor. The answer is a document with one row per check and `ok`.
"""

import tempfile
from pathlib import Path

import numpy as np

from core.products import runfolder
from core.vocabulary import PARAMETERS

E_PERCENT_TOLERANCE_POINTS = 1e-4
MAP_TOLERANCE_UAS = 1e-4
ERROR_COLUMNS = tuple(f"d_{name}" for name in PARAMETERS)


def recompute(stats: dict, out_dir: Path, progress=None) -> dict:
    """Run the experiment a stats.json document records into out_dir; returns the new stats.json."""
    from core.experiment.config import recorded_config

    config = recorded_config(stats)  # options the run predates: the values it used
    if config.get("model") == "analytic":
        from core.experiment.analytic import run_analytic
        from core.experiment.config import AnalyticConfig

        return run_analytic(AnalyticConfig.model_validate(config), out_dir, progress=progress)
    from core.experiment.config import RunConfig
    from core.experiment.pipeline import run_pipeline

    return run_pipeline(RunConfig.model_validate(config), out_dir, progress=progress)


def _tolerance(held: np.ndarray) -> np.ndarray:
    """Per value: MAP_TOLERANCE_UAS, or half a spacing of the value's own precision if that is coarser."""
    return np.maximum(MAP_TOLERANCE_UAS, 0.5 * np.spacing(np.abs(held).astype(held.dtype)).astype(np.float64))


def _check(quantity: str, difference: float, tolerance: float, unit: str, ok: bool, detail: str = "") -> dict:
    return {"quantity": quantity, "max_difference": difference, "tolerance": tolerance, "unit": unit, "ok": ok,
            "detail": detail}


def _e_percent_checks(held: dict, fresh: dict) -> list[dict]:
    checks = []
    for key in ("E_percent", "E_percent_raw"):
        a, b = np.asarray(held[key], float), np.asarray(fresh[key], float)
        difference = float(np.max(np.abs(a - b)))
        ok = a.shape == b.shape and difference <= E_PERCENT_TOLERANCE_POINTS * (1 + 1e-9)
        checks.append(_check(key, difference, E_PERCENT_TOLERANCE_POINTS, "percentage points", ok))
    return checks


def _map_checks(held_dir: Path, fresh_dir: Path) -> list[dict]:
    import healpy as hp

    checks = []
    for name in PARAMETERS:
        held = hp.read_map(runfolder.map_path(held_dir, name), nest=False, dtype=None)
        fresh = runfolder.read_parameter_map(fresh_dir, name)
        seen_held, seen_fresh = held != hp.UNSEEN, fresh != hp.UNSEEN
        same_pixels = held.shape == fresh.shape and bool(np.array_equal(seen_held, seen_fresh))
        if not same_pixels:
            checks.append(_check(f"map {name}", float("inf"), MAP_TOLERANCE_UAS, "uas", False,
                                 "the maps do not see the same pixels"))
            continue
        difference = np.abs(held[seen_held].astype(np.float64) - fresh[seen_held])
        worst = float(difference.max(initial=0.0))
        ok = bool(np.all(difference <= _tolerance(held[seen_held])))
        checks.append(_check(f"map {name}", worst, MAP_TOLERANCE_UAS, "uas", ok,
                             f"{int(seen_held.sum())} pixels, stored as {held.dtype}"))
    return checks


def _error_checks(held_dir: Path, fresh_dir: Path) -> list[dict]:
    held, fresh = runfolder.read_errors(held_dir), runfolder.read_errors(fresh_dir)
    fresh_ids = np.asarray(fresh["source_id"])
    order = np.argsort(fresh_ids)
    at = np.searchsorted(fresh_ids, np.asarray(held["source_id"]), sorter=order)
    at = np.clip(at, 0, len(order) - 1)
    rows = order[at]
    if not np.array_equal(fresh_ids[rows], np.asarray(held["source_id"])):
        return [_check("errors", float("inf"), MAP_TOLERANCE_UAS, "uas", False,
                       "sources of the folder missing from the recomputed run")]
    checks = []
    for name in ERROR_COLUMNS:
        a = np.asarray(held[name])
        b = np.asarray(fresh[name], dtype=np.float64)[rows]
        both = np.isfinite(a) & np.isfinite(b)
        same_solved = bool(np.array_equal(np.isfinite(a), np.isfinite(b)))
        difference = np.abs(a[both].astype(np.float64) - b[both])
        ok = same_solved and bool(np.all(difference <= _tolerance(a[both])))
        checks.append(_check(f"errors {name}", float(difference.max(initial=0.0)), MAP_TOLERANCE_UAS,
                             "uas/yr" if name.endswith("_yr") else "uas", ok, f"{len(a)} sources"))
    return checks


def reproduce(run_dir: Path, progress=None, keep: Path | None = None) -> dict:
    """Recompute `run_dir` from its own config and compare (see the module docstring); `keep` keeps the
    recomputed folder there."""
    run_dir = Path(run_dir)
    held = runfolder.read_stats(run_dir)
    with tempfile.TemporaryDirectory(prefix="gaiarel-reproduce-") as tmp:
        fresh_dir = Path(keep) if keep else Path(tmp) / "run"
        fresh = recompute(held, fresh_dir, progress)
        checks = _e_percent_checks(held, fresh) + _map_checks(run_dir, fresh_dir) + _error_checks(run_dir, fresh_dir)
    return {"run": str(run_dir), "config": held["config"], "provenance": held.get("provenance"),
            "checks": checks, "ok": all(check["ok"] for check in checks)}


def format_report(document: dict) -> str:
    """The checks as a table for a terminal."""
    lines = [f"{document['run']}: {'reproduced' if document['ok'] else 'NOT reproduced'}",
             f"{'quantity':<24}{'max difference':>16}{'tolerance':>12}  unit                 ok  detail"]
    for c in document["checks"]:
        lines.append(f"{c['quantity']:<24}{c['max_difference']:>16.3g}{c['tolerance']:>12.0e}  {c['unit']:<20} "
                     f"{'yes' if c['ok'] else 'NO':<4}{c['detail']}")
    return "\n".join(lines)
