"""Compute: documents of the REST API -> plot-ready arrays and texts (pure functions, no I/O).

Sky-plane offsets follow docs/physics.md, section Sun track: Delta alpha* = (alpha - alpha_0) cos delta_0 and
Delta delta = delta - delta_0 in mas. Sky-plane plots are drawn East (increasing alpha) to the left, at equal
scale (`equal_scale_ranges`).
"""

import datetime as dt
import math

import healpy as hp
import numpy as np

from core.physics.constants import DAYS_PER_JULIAN_YEAR
from core.physics.time import julian_epoch_to_jd
from core.products.stats import HISTOGRAM_FLOOR
from core.vocabulary import ADDABLE_BODIES, DEFAULT_BODIES, MINOR_BODY_NAMES, PARAMETERS

MAS_PER_DEG = 3.6e6
# Sky-map colours are clipped symmetrically at this percentile of |value| (hover shows the exact value).
COLOUR_PERCENTILE = 99.0
# Default map resolution: the largest nside whose non-empty pixels hold at least this many sources on average.
SOURCES_PER_PIXEL = 10
NSIDES = (1, 2, 4, 8, 16, 32, 64)
# Human names of the five catalogue parameters (the API keeps its field names) and their units.
PARAMETER_NAMES = {"ra_cosdec_uas": "α* error", "dec_uas": "δ error", "parallax_uas": "parallax error",
                   "pmra_uas_yr": "µα* error", "pmdec_uas_yr": "µδ error"}
PARAMETER_UNITS = {name: "µas/yr" if name.endswith("_uas_yr") else "µas" for name in PARAMETERS}
# The errors table's column of each parameter (GET /api/runs/{id}/errors).
ERROR_COLUMNS = {name: f"d_{name}" for name in PARAMETERS}


# Units of config fields named by their suffix (`field_label`).
FIELD_UNITS = (("_arcsec_s", "arcsec/s"), ("_rev_per_year", "rev/yr"), ("_uas", "µas"), ("_deg", "deg"),
               ("_seconds", "s"), ("_mjup", "M_J"), ("_au", "au"))


def field_label(name: str) -> str:
    """A config field's label with its unit: 'tolerance_uas' -> 'tolerance [µas]', 'knot_seconds' -> 'knot [s]'."""
    for suffix, unit in FIELD_UNITS:
        if name.endswith(suffix):
            return f"{name[:-len(suffix)].replace('_', ' ')} [{unit}]"
    return name.replace("_", " ")


def parameter_label(parameter: str) -> str:
    """'parallax error [µas]'."""
    return f"{PARAMETER_NAMES[parameter]} [{PARAMETER_UNITS[parameter]}]"


def _wrap_deg(delta_deg):
    return (np.asarray(delta_deg, dtype=np.float64) + 180.0) % 360.0 - 180.0


def _offsets_mas(ra_deg, dec_deg, ra0_deg, dec0_deg):
    """(Delta alpha*, Delta delta) mas of directions from reference directions (arrays or scalars)."""
    ra, dec = np.asarray(ra_deg, dtype=np.float64), np.asarray(dec_deg, dtype=np.float64)
    return (_wrap_deg(ra - ra0_deg) * np.cos(np.radians(dec0_deg)) * MAS_PER_DEG,
            (dec - np.asarray(dec0_deg, dtype=np.float64)) * MAS_PER_DEG)


def sky_offsets_mas(doc: dict, reference_index: int) -> dict:
    """k and n offsets (mas) from k at sample `reference_index`: {"k": (dra*, ddec), "n": (dra*, ddec)}."""
    ra0, dec0 = doc["k"]["ra_deg"][reference_index], doc["k"]["dec_deg"][reference_index]
    return {name: _offsets_mas(doc[name]["ra_deg"], doc[name]["dec_deg"], ra0, dec0) for name in ("k", "n")}


def deflection_offsets_mas(doc: dict) -> tuple[np.ndarray, np.ndarray]:
    """n - k at each sample (the pure deflection), (Delta alpha*, Delta delta) mas."""
    k = doc["k"]
    return _offsets_mas(doc["n"]["ra_deg"], doc["n"]["dec_deg"], np.asarray(k["ra_deg"]), np.asarray(k["dec_deg"]))


def julian_years(t_jd) -> np.ndarray:
    """TDB Julian dates -> Julian epochs (2000.0 at JD 2451545.0)."""
    return 2000.0 + (np.asarray(t_jd, dtype=np.float64) - float(julian_epoch_to_jd(2000.0))) / DAYS_PER_JULIAN_YEAR


def track_offsets(doc: dict) -> dict:
    """A track document -> {"t_jyear", "k": (dra*, ddec), "n": (dra*, ddec)} relative to k at mid-period."""
    t_jd = np.asarray(doc["t_jd"], dtype=np.float64)
    middle = int(np.argmin(np.abs(t_jd - 0.5 * (t_jd[0] + t_jd[-1]))))
    return {"t_jyear": julian_years(t_jd), **sky_offsets_mas(doc, middle)}


def encounter_window(doc: dict, half_window_days: float) -> dict:
    """The samples of an encounter document within +-half_window_days of t_c.

    {"dt_days", "deflection": (dra*, ddec) of n - k in mas, "psi_arcsec", "deflection_mas"} for the body.
    """
    dt = np.asarray(doc["t_jd"], dtype=np.float64) - doc["tc_jd"]
    inside = np.abs(dt) <= half_window_days
    body = doc["per_body"][doc["body"]]
    return {
        "dt_days": dt[inside],
        "deflection": tuple(a[inside] for a in deflection_offsets_mas(doc)),
        "psi_arcsec": np.asarray(body["psi_deg"], dtype=np.float64)[inside] * 3600.0,
        "deflection_mas": np.asarray(body["deflection_mas"], dtype=np.float64)[inside],
    }


def nice_step(span: float, target: int = 8) -> float:
    """A 1-2-5 step giving about `target` intervals over `span`."""
    raw = span / max(target, 1)
    decade = 10.0 ** math.floor(math.log10(raw))
    return next(m * decade for m in (1.0, 2.0, 5.0, 10.0) if m * decade >= raw)


# Tick labels along the deflection curve closer than this fraction of its extent to a labelled one stay blank.
TICK_LABEL_SPACING = 0.06


def time_ticks(window: dict, half_window_days: float) -> dict:
    """Ticks along the deflection curve at t - t_c = multiples of a 1-2-5 step: {"x", "y", "dt", "text"}.

    Ticks cover the time the deflection exceeds a tenth of its peak (the visible part of the curve), about 8
    of them; positions are n - k interpolated linearly in time between the samples.
    A label closer than TICK_LABEL_SPACING of the curve's extent to the previous labelled tick is left blank.
    """
    dt, magnitude = window["dt_days"], np.hypot(*window["deflection"])
    visible = dt[magnitude >= 0.1 * magnitude.max()]
    span = float(visible.max() - visible.min()) if visible.size > 1 else 2.0 * half_window_days
    step = nice_step(max(span, 1e-6))
    low, high = (visible.min(), visible.max()) if visible.size > 1 else (dt.min(), dt.max())
    ticks = np.arange(math.ceil(low / step), math.floor(high / step) + 1) * step
    x, y = (np.interp(ticks, dt, axis) for axis in window["deflection"])
    extent = max(float(magnitude.max()), 1e-12)
    text, last = [], None
    for t, px, py in zip(ticks, x, y, strict=False):
        if last is not None and math.hypot(px - last[0], py - last[1]) < TICK_LABEL_SPACING * extent:
            text.append("")
            continue
        text.append(f"{t:+g} d" if abs(t) > 1e-12 else "t_c")
        last = (px, py)
    return {"x": x, "y": y, "dt": ticks, "text": text}


def equal_scale_ranges(x, y, frame_width: int, frame_height: int, pad: float = 0.08):
    """Axis ranges at one data unit per pixel scale on both axes, x flipped (East, increasing x, to the left).

    Returns ((x_left, x_right), (y_bottom, y_top)) with x_left > x_right, covering every finite point with a
    margin of `pad` of the larger span, and (x_left - x_right) / frame_width == (y_top - y_bottom) / frame_height.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    x_low, x_high = (float(x.min()), float(x.max())) if x.size else (-1.0, 1.0)
    y_low, y_high = (float(y.min()), float(y.max())) if y.size else (-1.0, 1.0)
    per_pixel = max(x_high - x_low, 1e-12) / frame_width, max(y_high - y_low, 1e-12) / frame_height
    scale = max(per_pixel) * (1.0 + 2.0 * pad)
    x_mid, y_mid = 0.5 * (x_low + x_high), 0.5 * (y_low + y_high)
    half_x, half_y = 0.5 * scale * frame_width, 0.5 * scale * frame_height
    return (x_mid + half_x, x_mid - half_x), (y_mid - half_y, y_mid + half_y)


def circle(x0: float, y0: float, radius: float, n: int = 181):
    """(x, y) of a circle, n points, closed."""
    angle = np.linspace(0.0, 2.0 * np.pi, n)
    return x0 + radius * np.cos(angle), y0 + radius * np.sin(angle)


def folded_histogram(histogram: dict, floor=HISTOGRAM_FLOOR) -> dict:
    """stats.json histogram (the symmetric-log grid) folded to |error|: per bin [left, right] of |error| the
    counts of positive and of negative errors, and the number inside the central bin |error| < floor.

    {"left", "right", "positive", "negative", "below_floor", "floor"}; the bins are equal in log10 |error|.
    """
    edges = np.asarray(histogram["edges"], dtype=np.float64)
    counts = np.asarray(histogram["counts"], dtype=np.float64)
    centre = int(np.searchsorted(edges, 0.0)) - 1  # the bin [-floor, floor]
    positive_edges = edges[centre + 1:]
    negative = counts[:centre][::-1]
    positive = counts[centre + 1:]
    return {"left": positive_edges[:-1], "right": positive_edges[1:], "positive": positive, "negative": negative,
            "below_floor": int(counts[centre]), "floor": float(floor)}


def sky_map_arrays(doc: dict) -> dict:
    """A map document -> {"values" float64 (NaN = empty), "counts" int64, "nside", "floor"}.

    Counts and the numerical floor come from the API (contract of issue 14); a document without them gives
    count -1 in non-empty pixels (unknown) and floor 0.
    """
    values = np.array([np.nan if v is None else v for v in doc["values"]], dtype=np.float64)
    counts = doc.get("counts")
    counts = (np.asarray(counts, dtype=np.int64) if counts is not None
              else np.where(np.isfinite(values), -1, 0).astype(np.int64))
    return {"values": values, "counts": counts, "nside": int(doc["nside"]),
            "floor": float(doc.get("numerical_floor") or 0.0)}


def default_nside(n_sources: int) -> int:
    """The largest nside of NSIDES with at least SOURCES_PER_PIXEL sources per pixel for a uniform sky."""
    fitting = [nside for nside in NSIDES if n_sources >= SOURCES_PER_PIXEL * hp.nside2npix(nside)]
    return fitting[-1] if fitting else NSIDES[0]


def difference_map(a: dict, b: dict) -> dict:
    """Map a minus map b (same nside): NaN where either is empty; counts of a; the larger floor."""
    if a["nside"] != b["nside"]:
        raise ValueError(f"maps of nside {a['nside']} and {b['nside']} cannot be differenced")
    return {"values": a["values"] - b["values"], "counts": np.where(np.isfinite(b["values"]), a["counts"], 0),
            "nside": a["nside"], "floor": max(a["floor"], b["floor"])}


def symmetric_limit(values, floor: float = 0.0, percentile=COLOUR_PERCENTILE) -> float:
    """The colour limit L of a signed map (scale -L..L): that percentile of |finite values| above the floor;
    1 if none."""
    magnitudes = np.abs(np.asarray(values, dtype=np.float64))
    magnitudes = magnitudes[np.isfinite(magnitudes) & (magnitudes >= floor)]
    limit = float(np.percentile(magnitudes, percentile)) if magnitudes.size else 0.0
    return limit if limit > 0.0 else 1.0


def colour_values(values, limit: float, floor: float) -> np.ndarray:
    """Values for a colour mapper low..high = -limit..limit: clipped to +-limit, NaN kept (empty pixel), and
    |value| < floor set below the range (-2 limit) so that the mapper's low colour marks it."""
    values = np.asarray(values, dtype=np.float64)
    clipped = np.clip(values, -limit, limit)
    return np.where(np.abs(values) < floor, -2.0 * limit, clipped)


def boxplot_rows(stats_by_run: dict[str, dict], names: dict[str, str] | None = None) -> dict:
    """Box-plot columns over runs and parameters from stats.json "parameters" (q1, median, q3, min, max).

    {"factor": [(parameter label, run name), ...], "q1", "median", "q3", "min", "max"} in the order of PARAMETERS.
    """
    names = names or {}
    rows = {"factor": [], "q1": [], "median": [], "q3": [], "min": [], "max": []}
    for parameter in PARAMETERS:
        for run_id, stats in stats_by_run.items():
            summary = stats["parameters"][parameter]
            rows["factor"].append((parameter_label(parameter), names.get(run_id, run_id)))
            for key in ("q1", "median", "q3", "min", "max"):
                rows[key].append(summary[key])
    return rows


def symlog(values, floor=HISTOGRAM_FLOOR):
    """Symmetric-log axis coordinate: x / floor inside [-floor, floor], sign(x) (1 + log10(|x| / floor)) outside."""
    x = np.asarray(values, dtype=np.float64)
    magnitude = np.abs(x) / floor
    return np.where(magnitude <= 1.0, x / floor, np.sign(x) * (1.0 + np.log10(np.maximum(magnitude, 1.0))))


def symlog_ticks(limit, floor=HISTOGRAM_FLOOR, max_per_side=4) -> list[tuple[float, str]]:
    """(position, label) ticks at 0 and +-floor 10^(j-1) out to `limit` on the `symlog` axis."""
    top = int(np.ceil(max(float(symlog(abs(limit), floor)), 1.0)))
    step = int(np.ceil(top / max_per_side))
    ticks = [(0.0, "0")]
    for j in range(step, top + 1, step):
        label = f"{floor * 10.0 ** (j - 1):g}"
        ticks += [(float(j), label), (float(-j), f"-{label}")]
    return sorted(ticks)


def e_percent_text(percent, n_sources: int, interval=None) -> str:
    """E% written to the resolution of one source in n (at most two decimals from 1 % up): '98.80 %',
    '0.0012 %' (n = 1e6), '0 %', 'n/a'; with the run's Wilson 95 % interval when it has one ('98.80 % [98.6, 99.0]')."""
    if percent is None or not np.isfinite(percent):
        return "n/a"
    if percent == 0 and not interval:
        return "0 %"
    resolution = max(0, math.ceil(-math.log10(100.0 / max(int(n_sources), 1))))
    decimals = min(2, resolution) if abs(percent) >= 1 else resolution
    text = f"{percent:.{decimals}f} %"
    if interval:
        low, high = interval
        width = max(1, decimals - 1) if abs(percent) >= 1 else decimals
        text += f" [{low:.{width}f}, {high:.{width}f}]"
    return text


def e_percent_rows(stats: dict) -> dict:
    """The E%(kappa) table as written: {"kappa", "E_percent", "E_percent_raw"} (texts, `e_percent_text`, with the
    95 % intervals "E_percent_ci95" / "E_percent_raw_ci95" where stats.json has them)."""
    n, kappa = stats["n_sources"], stats["kappa"]

    def texts(key):
        values = stats.get(key) or [None] * len(kappa)
        intervals = stats.get(f"{key}_ci95") or [None] * len(kappa)
        return [e_percent_text(value, n, interval) for value, interval in zip(values, intervals, strict=True)]

    return {"kappa": [f"{k:g}" for k in kappa], "E_percent": texts("E_percent"),
            "E_percent_raw": texts("E_percent_raw")}


def run_model(config: dict) -> str:
    """'analytic' for runs of `gaiarel analytic` (config "model"), else 'solver'."""
    return "analytic" if config.get("model") == "analytic" else "solver"


def missing_effects(config: dict) -> list[str]:
    """A run config's missing effects as a list (older configs give one name)."""
    missing = config.get("missing") or []
    return [missing] if isinstance(missing, str) else list(missing)


def count_text(n) -> str:
    """1000000 -> '1e6', 20000 -> '2e4', 1234 -> '1234'."""
    n = int(n)
    if n >= 1000:
        exponent = int(math.floor(math.log10(n)))
        mantissa = n / 10 ** exponent
        if mantissa == int(mantissa):
            return f"{int(mantissa)}e{exponent}"
    return str(n)


# Plain names of the effects and bodies (the API keeps its identifiers).
EFFECT_NAMES = {"alpha-cen": "alpha Cen", "quadrupoles": "the quadrupoles",
                "relativistic-aberration": "relativistic aberration",
                **{body: body.capitalize() for body in (*DEFAULT_BODIES, *MINOR_BODY_NAMES)}}


def effect_name(effect: str) -> str:
    """'jupiter' -> 'Jupiter', 'alpha-cen' -> 'alpha Cen', 'relativistic-aberration' -> 'relativistic aberration'."""
    return EFFECT_NAMES.get(effect, effect.replace("-", " "))


def _period_years(config: dict) -> float | None:
    try:
        start, end = (dt.datetime.fromisoformat(config[key]) for key in ("start", "end"))
    except (KeyError, TypeError, ValueError):
        return None
    return (end - start).total_seconds() / 86400.0 / DAYS_PER_JULIAN_YEAR


def run_name(run: dict) -> str:
    """The API's `name` when given, else the run in words: 'no Jupiter, 1e6 sources, 5 yr' ('full model' when
    nothing is left out; a body outside the full model that the run adds to the truth and leaves out of the fit
    as '+ alpha Cen (added to the truth)'), with ', analytic' for the analytic model."""
    if run.get("name"):
        return run["name"]
    config = run.get("config") or {}
    missing = missing_effects(config)
    left_out = [effect_name(m) for m in missing if m not in ADDABLE_BODIES]
    added = [f"+ {effect_name(m)} (added to the truth)" for m in missing if m in ADDABLE_BODIES]
    if config.get("extra_deflectors"):
        added.append("+ extra deflector (in the truth)")
    words = " ".join(filter(None, ["no " + ", ".join(left_out) if left_out else "", *added])) or "full model"
    parts = [words]
    if config.get("sources"):
        parts.append(f"{count_text(config['sources'])} sources")
    years = _period_years(config)
    if years is not None:
        parts.append(f"{years:.2g} yr")
    if run_model(config) == "analytic":
        parts.append("analytic")
    return ", ".join(parts)


def duration_text(seconds) -> str:
    """'' for None, else '42 s', '3 min 05 s' or '1 h 02 min'."""
    if seconds is None:
        return ""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


def progress_text(run: dict) -> str:
    """'solving: PCG iteration 12, 40 % of the stage; elapsed 1 min 02 s, ETA 30 s' (fields present only)."""
    parts = [run.get("stage") or run["status"]]
    if run.get("iteration") is not None:
        parts.append(f"PCG iteration {run['iteration']}")
    if run.get("stage_progress") is not None:
        parts.append(f"{100 * run['stage_progress']:.0f} % of the stage")
    times = []
    if run.get("elapsed_s") is not None:
        times.append(f"elapsed {duration_text(run['elapsed_s'])}")
    if run.get("eta_s") is not None:
        times.append(f"ETA {duration_text(run['eta_s'])}")
    return ", ".join(parts) + ("; " + ", ".join(times) if times else "")


RUN_COLUMNS = ("name", "kind", "status", "progress", "sources", "missing", "created", "results", "id")


def results_link(run_id: str) -> str:
    """The dashboard URL of a run's Results (the page state in the query string)."""
    return f"?tab=results&run={run_id}"


def runs_rows(runs: list[dict]) -> dict:
    """GET /api/runs data -> the columns of the runs table (RUN_COLUMNS); 'results' is a link for done runs."""
    rows = {name: [] for name in RUN_COLUMNS}
    for run in runs:
        config = run["config"]
        values = (run_name(run), run.get("kind") or run_model(config), run["status"], progress_text(run)
                  if run["status"] in ("queued", "running") else f"{100 * run['progress']:.0f} %",
                  config.get("sources"), ", ".join(missing_effects(config)) or "none",
                  run["created_at"][:19].replace("T", " "),
                  results_link(run["id"]) if run["status"] == "done" else "", run["id"])
        for name, value in zip(RUN_COLUMNS, values, strict=False):
            rows[name].append(value)
    return rows


# What makes a solver run and an analytic run comparable: the same catalogue, sources, period and effects left out
# (missing, extra deflectors, user bodies) and the same zero-point handling; their names in words.
SETUP_FIELDS = {"catalog": "catalogue", "sources": "sources", "start": "start", "end": "end",
                "missing": "missing effects",
                "extra_deflectors": "extra deflectors", "bodies": "added bodies",
                "keep_parallax_zero_point": "zero-point handling"}


def setup_differences(a: dict, b: dict) -> list[str]:
    """The SETUP_FIELDS (in words) in which two run configs differ."""
    def value(config, field):
        return sorted(missing_effects(config)) if field == "missing" else (config.get(field) or None)
    return [words for field, words in SETUP_FIELDS.items() if value(a, field) != value(b, field)]


def counterpart_runs(run: dict, runs: list[dict]) -> list[dict]:
    """Done runs of the other model (solver vs analytic) of the same setup (`setup_differences` empty), newest
    first."""
    return [other for other in _other_model_runs(run, runs) if not setup_differences(run["config"], other["config"])]


def _other_model_runs(run: dict, runs: list[dict]) -> list[dict]:
    model = run_model(run["config"])
    return [other for other in runs if other["status"] == "done" and other["id"] != run["id"]
            and run_model(other["config"]) != model]


def nothing_to_compare_text(run: dict, runs: list[dict]) -> str:
    """Why a run has no solver-vs-analytic comparison: no done run of the other model, or how the closest differs."""
    other_model = "solver" if run_model(run["config"]) == "analytic" else "analytic"
    others = _other_model_runs(run, runs)
    if not others:
        return f"Solver vs analytic: nothing to compare: no done {other_model} run."
    closest = min(others, key=lambda other: len(setup_differences(run["config"], other["config"])))
    return (f"Solver vs analytic: nothing to compare: no done {other_model} run with the same catalogue, sources, "
            f"period and missing effects (the closest, {run_name(closest)} `{closest['id']}`, differs in "
            f"{', '.join(setup_differences(run['config'], closest['config']))}).")


def comparison_rows(solver: dict, analytic: dict) -> dict:
    """Solver vs analytic statistics: {"statistic", "solver", "analytic", "ratio"} (ratio = analytic / solver).

    Positional and proper-motion maxima are separate rows (µas and µas/yr are not mixed)."""
    names, s_values, a_values = [], [], []
    for kappa, s, a in zip(solver["kappa"], solver["E_percent"], analytic["E_percent"], strict=False):
        names.append(f"E% at κ = {kappa:g}")
        s_values.append(s)
        a_values.append(a)
    for parameter in PARAMETERS:
        for key, word in (("std", "std"), ("max_abs", "max |·|")):
            names.append(f"{PARAMETER_NAMES[parameter]} {word} [{PARAMETER_UNITS[parameter]}]")
            s_values.append(solver["parameters"][parameter][key])
            a_values.append(analytic["parameters"][parameter][key])
    s_arr, a_arr = np.asarray(s_values, dtype=np.float64), np.asarray(a_values, dtype=np.float64)
    ratio = np.divide(a_arr, s_arr, out=np.full_like(s_arr, np.nan), where=s_arr != 0)
    return {"statistic": names, "solver": s_arr, "analytic": a_arr, "ratio": ratio}


MAX_ERROR, ZERO_POINT = "max |error| [µas, µas/yr]", "parallax zero-point [µas]"


ZERO_POINT_CHOICES = {"removed": "E_percent", "kept": "E_percent_raw"}


def study_rows(table: dict, zero_point: str = "removed", threshold_percent: float = 1.0) -> dict:
    """A study's table (study.json) -> columns of the 'which effects matter' table, one row per truncation:
    {"truncation", "E% κ=<k>" per kappa (texts, `e_percent_text`, with the interval where the study has one),
    "above_<i>" per kappa (1 above threshold_percent, 0 within, -1 no value: the cell's colour), MAX_ERROR,
    ZERO_POINT, "results"} (link to its run). zero_point: 'removed' (E_percent) or 'kept' (E_percent_raw)."""
    key, n = ZERO_POINT_CHOICES[zero_point], table["n_sources"]
    columns = {"truncation": []}
    columns.update({f"E% κ={kappa:g}": [] for kappa in table["kappa"]})
    columns.update({MAX_ERROR: [], ZERO_POINT: [], "results": []})
    columns.update({f"above_{i}": [] for i in range(len(table["kappa"]))})
    for row in table["rows"]:
        columns["truncation"].append(row["label"])
        values = row.get(key) or [None] * len(table["kappa"])
        intervals = row.get(f"{key}_ci95") or [None] * len(table["kappa"])
        for i, (kappa, value, interval) in enumerate(zip(table["kappa"], values, intervals, strict=True)):
            columns[f"E% κ={kappa:g}"].append(e_percent_text(value, n, interval))
            columns[f"above_{i}"].append(-1 if value is None else int(value > threshold_percent))
        columns[MAX_ERROR].append(np.nan if row["max_abs_error"] is None else row["max_abs_error"])
        zero_point_uas = row.get("parallax_zero_point_uas")
        columns[ZERO_POINT].append(np.nan if zero_point_uas is None else zero_point_uas)
        columns["results"].append(results_link(row["run_id"]) if row.get("run_id") else "")
    return columns


def study_csv(table: dict) -> str:
    """The study's table as CSV: one row per truncation, E% with the zero-point removed and kept per kappa (%),
    the largest error (µas, µas/yr) and the parallax zero-point (µas)."""
    header = ["truncation", *(f"E_percent_kappa_{k:g}" for k in table["kappa"]),
              *(f"E_percent_raw_kappa_{k:g}" for k in table["kappa"]), "max_abs_error", "parallax_zero_point_uas"]
    lines = [",".join(header)]
    for row in table["rows"]:
        values = [*(row.get("E_percent") or [None] * len(table["kappa"])),
                  *(row.get("E_percent_raw") or [None] * len(table["kappa"])), row.get("max_abs_error"),
                  row.get("parallax_zero_point_uas")]
        lines.append(",".join([row["label"], *("" if v is None else repr(float(v)) for v in values)]))
    return "\n".join(lines) + "\n"


def shipped_text(stats: dict) -> str:
    """What the run's per-source table holds: every source, or only the most affected ones it ships."""
    shipped, n = stats.get("shipped_sources"), stats.get("n_sources")
    if shipped is None or n is None or shipped >= n:
        return "The run's table holds all its sources."
    return (f"The run ships only its {shipped} most affected sources of {n} ({stats.get('shipped_selection') or ''}):"
            " a pixel lists those of them that lie in it.")


def source_rows(columns: dict, keep=None) -> dict:
    """Columns of GET /api/runs/{id}/errors -> the source list {"source_id", "ra_deg", "dec_deg",
    <PARAMETERS>}, limited to the rows where `keep` (a boolean array) is true."""
    n = len(columns.get("source_id", ()))
    keep = np.ones(n, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    out = {name: np.asarray(columns[name])[keep] for name in ("source_id", "ra_deg", "dec_deg")}
    out.update({name: np.asarray(columns[ERROR_COLUMNS[name]], dtype=np.float64)[keep] for name in PARAMETERS})
    return out


def in_pixels(columns: dict, nside: int, pixels) -> np.ndarray:
    """Boolean mask of the errors-table rows whose (ra, dec) lie in any of the RING `pixels` at `nside`."""
    ra = np.radians(np.asarray(columns.get("ra_deg", ()), dtype=np.float64))
    dec = np.radians(np.asarray(columns.get("dec_deg", ()), dtype=np.float64))
    return np.isin(hp.ang2pix(nside, 0.5 * np.pi - dec, ra), np.asarray(pixels, dtype=np.int64))


def nearest_row(columns: dict, ra_deg: float, dec_deg: float) -> tuple[int, float] | None:
    """(row index, separation arcsec) of the errors-table row nearest to (ra, dec) deg; None if empty."""
    ra = np.radians(np.asarray(columns.get("ra_deg", ()), dtype=np.float64))
    if ra.size == 0:
        return None
    dec = np.radians(np.asarray(columns["dec_deg"], dtype=np.float64))
    ra0, dec0 = np.radians(ra_deg), np.radians(dec_deg)
    cos_sep = np.sin(dec) * np.sin(dec0) + np.cos(dec) * np.cos(dec0) * np.cos(ra - ra0)
    best = int(np.argmax(cos_sep))
    return best, float(np.degrees(np.arccos(np.clip(cos_sep[best], -1.0, 1.0))) * 3600.0)


# Which bodies (POST /api/selection) and a body's cross section (POST /api/cross-section).
SELECTED, LEFT_OUT = "in the model", "left out"
NO_BODY_IN_THE_MODEL = "all left out"
UNIX_EPOCH_JD = 2440587.5
MS_PER_DAY = 86_400_000.0


def percent_text(percent: float) -> str:
    """A percentage with 3 significant digits: 0.0840 -> '0.084 %', 0 -> '0 %'."""
    return f"{percent:.3g} %"


def accuracy_text(doc: dict) -> str:
    """'E%(1 µas)': E% at the selection's required accuracy."""
    return f"E%({doc['accuracy_uas']:g} µas)"


def ranking_rows(doc: dict) -> dict:
    """The ranking table of a selection document: one row per candidate, largest E%(E) first, with whether the
    selected set contains it."""
    selected = set(doc["selected"])
    ranking = doc["ranking"]
    return {"model": [SELECTED if row["name"] in selected else LEFT_OUT for row in ranking],
            "body": [row["name"] for row in ranking],
            "gm_km3_s2": [row["gm_km3_s2"] for row in ranking],
            "E_percent": [row["E_percent"] for row in ranking],
            "max_abs_error_uas": [row["max_abs_error_uas"] for row in ranking],
            "borderline": ["borderline" if row["borderline"] else "" for row in ranking]}


def step_rows(doc: dict) -> dict:
    """The greedy steps: {"step": 'all left out', '+ sun', ..., "E_percent_left", "within_limit"}: E%(E) of
    the bodies still left out after each body is put into the model."""
    steps = doc["steps"]
    return {"step": [NO_BODY_IN_THE_MODEL if s["added"] is None else f"+ {s['added']}" for s in steps],
            "E_percent_left": [s["E_percent_left"] for s in steps],
            "within_limit": [s["E_percent_left"] <= doc["limit_percent"] for s in steps]}


def confirmation_rows(doc: dict) -> dict:
    """The borderline candidates refitted with the global solve: analytic and solve E%(E) at the same n."""
    rows = doc["confirmation"]
    return {"body": [row["name"] for row in rows], "sources": [row["n_sources"] for row in rows],
            "analytic_E_percent": [row["analytic_E_percent"] for row in rows],
            "solve_E_percent": [row["solve_E_percent"] for row in rows],
            "agree": ["yes" if row["agree"] else "NO" for row in rows]}


def period_text(scenario: dict) -> str:
    """'2014-01-01 .. 2019-01-01' of a scenario document."""
    return f"{scenario['start'][:10]} .. {scenario['end'][:10]}"


def selection_summary(doc: dict) -> str:
    """The selected set in words: the bodies, whether the set is proven minimal, E%(E) of the rest against the
    limit 100 F, and what it was computed on."""
    selected, left_out, config = doc["selected"], doc["left_out"], doc["config"]
    e_text, limit = accuracy_text(doc), percent_text(doc["limit_percent"])
    if selected:
        head = f"### The model must contain: **{', '.join(selected)}**"
    else:
        head = "### No candidate is needed: every one can be left out"
    proof = ("proven minimal: no smaller set of the candidates keeps within the limit" if doc["minimal_proven"] else
             "the greedy set, **not proven minimal** (too many smaller subsets to try)")
    greedy = [s["added"] for s in doc["steps"] if s["added"]]
    if set(greedy) != set(selected):
        proof += f"; smaller than the greedy set of the steps ({', '.join(greedy)})"
    rest = f"with {', '.join(left_out)} left out" if left_out else "with nothing left out"
    zero_point = "parallax zero-point removed" if doc["parallax_zero_point_removed"] else "parallax zero-point kept"
    return (f"{head}\n\n{proof}.\n\n{rest}: {e_text} = **{percent_text(doc['E_percent_left'])}** of the sources, "
            f"limit 100·F = {limit} (F = {doc['fraction']:g}).\n\n{doc['n_sources']} sources ({config['catalog']}), "
            f"{doc['n_observations']} AL observations, {config['scenario']} mission ({period_text(doc['scenario'])}); "
            f"{zero_point}; computed in {doc['timings_s']['total']:.1f} s.")


def confirmation_text(doc: dict) -> str:
    """What the confirmation of the borderline candidates did (and did not) check."""
    config, borderline = doc["config"], [row["name"] for row in doc["ranking"] if row["borderline"]]
    if not borderline:
        text = (f"No borderline candidate (none has {accuracy_text(doc)} within a factor "
                f"{config['borderline_factor']:g} of 100·F).")
    elif not config["confirm_sources"]:
        text = (f"Borderline: {', '.join(borderline)}; not refitted with the global solve (confirm sources = 0).")
    else:
        text = (f"Borderline: {', '.join(borderline)}, refitted with the global solve (attitude fitted, frame "
                f"removed) at {config['confirm_sources']} sources; 'agree': both on the same side of 100·F.")
    return text + (f"\n\n{doc['confirmation_note']}" if doc.get("confirmation_note") else "")


def jd_to_unix_ms(t_jd) -> np.ndarray:
    """TDB Julian dates -> ms since 1970-01-01 for a datetime axis (TDB - UTC, ~69 s, is far below its ticks)."""
    return (np.asarray(t_jd, dtype=np.float64) - UNIX_EPOCH_JD) * MS_PER_DAY


def padded_range(values, pad: float = 0.08) -> dict:
    """{"start", "end"} of a linear axis holding `values` with a margin of `pad` of their span (or of their
    size, when constant) on both sides."""
    values = np.asarray(values, dtype=np.float64)
    low, high = float(values.min()), float(values.max())
    margin = pad * ((high - low) or abs(high) or 1.0)
    return {"start": low - margin, "end": high + margin}


def iso_date(t_jd: float) -> str:
    """'2014-01-01' of a TDB Julian date."""
    return str(np.datetime64(int(round(float(jd_to_unix_ms(t_jd)))), "ms").astype("datetime64[D]"))


def cross_section_summary(doc: dict) -> str:
    """How much of the sky and of the catalogue the body deflects beyond the level at least once, in words."""
    config = doc["config"]
    affected = round(doc["catalog_fraction"] * doc["n_catalog_sources"])
    resolution = (f"HEALPix nside {doc['nside']}, {doc['n_nodes']} time nodes" if doc["resolved"] else
                  "**not resolved**: the caps are too small for the grid, the swept-band estimate is the better "
                  "figure (an upper bound)")
    return (f"### {doc['body']}: deflection ≥ {doc['level_uas']:g} µas at least once over "
            f"{iso_date(doc['t_start_jd'])} .. {iso_date(doc['t_end_jd'])}\n\n"
            f"- **sky**: {percent_text(100 * doc['sky_fraction'])} ({resolution})\n"
            f"- **swept-band estimate**: {percent_text(100 * doc['band_estimate_fraction'])} (an upper bound: "
            "retrograde loops are counted twice)\n"
            f"- **catalogue**: {percent_text(100 * doc['catalog_fraction'])}, {affected} of {doc['n_catalog_sources']} "
            f"{config['catalog']} sources\n\n"
            f"GM = {doc['gm_km3_s2']:.4g} km³/s²; 2 m / d from {doc['two_m_over_d_uas']['min']:.3g} to "
            f"{doc['two_m_over_d_uas']['max']:.3g} µas; cap radius ψ_L from {doc['cap_radius_deg']['min']:.3g}° to "
            f"{doc['cap_radius_deg']['max']:.3g}°.")
