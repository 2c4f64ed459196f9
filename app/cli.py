"""The `gaiarel` command line, the one owner of every command: limb, track, encounter, solve, study,
analytic, compare, select, cross-section, lens, serve, precompute and reproduce.

The options of track, encounter, solve, study and analytic are generated from the pydantic models that the
REST API validates with too (`TrackQuery`, `EncounterQuery`, `RunConfig`, `StudyConfig`, `AnalyticConfig`):
one `--kebab-name` per field, its type, choices, default and help from the field. Bad input exits 2 with one
line naming the option; tables are printed for people, `--json` for scripts.
"""

import argparse
import json
import os
import sys
import types
import typing
from pathlib import Path

from pydantic import BaseModel, ValidationError

from core.errors import FieldError

DASK_SCHEDULER_VARIABLE = "GAIAREL_DASK_SCHEDULER"
HIDDEN_MAX_SOURCES = 5_000_000  # the CLI's own ceiling (--max-sources, hidden); services configure theirs


class NotReproduced(Exception):
    """`gaiarel reproduce` found a difference beyond its tolerances (exit status 1)."""


class UsageError(Exception):
    """Bad command-line input; the message names the option."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{self.prog}: error: {message}")


def option_name(field: str) -> str:
    """The command-line spelling of a model field: 'step_days' -> '--step-days'."""
    return "--" + field.replace("_", "-")


def _jyear(text):
    from core.physics.time import parse_julian_epoch

    try:
        return parse_julian_epoch(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _literal_choices(annotation):
    if typing.get_origin(annotation) is typing.Literal:
        return list(typing.get_args(annotation))
    return None


def _scalar(annotation):
    """(type, choices) of a scalar field annotation; `X | None` is X."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        annotation = next(a for a in typing.get_args(annotation) if a is not type(None))
    choices = _literal_choices(annotation)
    if choices is not None:
        return type(choices[0]), choices
    return (annotation if annotation in (int, float, str) else str), None


def _default_text(field):
    """The field's default as the help shows it (None: no default worth showing)."""
    if field.is_required():
        return None
    default = field.default_factory() if field.default_factory else field.default
    if isinstance(default, list):
        return ",".join(map(str, default)) or "none"
    return None if default is None else default


def _help(field, list_of=None):
    text = field.description or ""
    if list_of:
        text += f"; comma-separated, each one of {','.join(map(str, list_of))}"
    default = None if field.annotation is bool else _default_text(field)
    if default is not None:
        text = f"{text} (default {default})" if text else f"default {default}"
    return text.replace("%", "%%")


def add_model_options(parser, model: type[BaseModel], *, exclude=(), flags=None, types_=None, repeatable=()):
    """One option per field of `model` (not in `exclude`); every value defaults to None (= the model's default).

    `flags` renames an option (e.g. {"retarded_time": "--no-retarded"}); `types_` gives a field's argument
    type (e.g. Julian epochs); a `repeatable` list field takes one value per use of its option. Booleans are
    switches (a default-True field's switch stores False), other lists are comma-separated text the model
    splits. Fields with no default are required.
    """
    flags, types_ = flags or {}, types_ or {}
    for name, field in model.model_fields.items():
        if name in exclude:
            continue
        kwargs = {"dest": name, "default": None}
        if field.annotation is bool:
            off = field.default is True
            kwargs.update(action="store_false" if off else "store_true",
                          help=("turns off: " if off else "") + _help(field))
        elif typing.get_origin(field.annotation) is list:
            item = typing.get_args(field.annotation)[0]
            kwargs.update(type=types_.get(name, str), help=_help(field, _literal_choices(item)))
            if name in repeatable:
                kwargs.update(action="append", default=[], help=_help(field))
        else:
            kind, choices = _scalar(field.annotation)
            kwargs.update(type=types_.get(name, kind), required=field.is_required(), help=_help(field),
                          choices=choices)
        parser.add_argument(flags.get(name, option_name(name)), **kwargs)


def model_fields(args, model: type[BaseModel], exclude=()) -> dict:
    """The fields of `model` given on the command line (None = not given: the model's default applies)."""
    return {name: getattr(args, name) for name in model.model_fields
            if name not in exclude and getattr(args, name, None) is not None}


def _validated(model: type[BaseModel], fields: dict, context=None):
    """model_validate(fields); a ValidationError becomes one line naming the first invalid option."""
    from core.experiment.config import describe_errors

    try:
        return model.model_validate(fields, context=context)
    except ValidationError as exc:
        field, _, message = describe_errors(exc).partition(":")
        raise ValueError(f"{option_name(field)}:{message}") from None


def _validated_run(model, fields, max_sources):
    """A run/study/analytic config, checked against the cost model with this machine's limits too."""
    from core.experiment.cost import CostLimits

    config = _validated(model, fields, context={"limits": CostLimits.local(max_sources)})
    if config.sources > max_sources:
        raise ValueError(f"--sources must be within 1..{max_sources}, got {config.sources}")
    return config


def _extra_deflectors(specs):
    from core.experiment.config import ExtraDeflector

    try:
        return [ExtraDeflector.from_spec(s) for s in specs]
    except ValueError as exc:
        raise ValueError(f"--extra-deflector: {exc}") from None


def _user_bodies(specs, option="--body"):
    """The user bodies of repeated SPEC options; a kernel is opened here, so a missing body fails before the run."""
    from core.experiment.config import SpkBody, parse_user_body
    from core.physics.ephemeris import default_ephemeris

    try:
        bodies = [parse_user_body(s) for s in specs]
        for body in bodies:
            if isinstance(body, SpkBody):
                body.deflector(default_ephemeris())
    except ValueError as exc:
        raise ValueError(f"{option}: {exc}") from None
    return bodies


def _print_json(doc):
    json.dump(doc, sys.stdout)
    sys.stdout.write("\n")


def progress_bar():
    """A one-line progress display on a terminal (stderr), silent otherwise."""
    if not sys.stderr.isatty():
        return None
    state = {"stage": None}

    def show(stage, fraction):
        width = 30
        filled = int(round(width * min(max(fraction, 0.0), 1.0)))
        if state["stage"] not in (None, stage):
            sys.stderr.write("\n")  # each stage keeps its own finished line
        sys.stderr.write(f"\r{stage:<13}[{'#' * filled}{'.' * (width - filled)}] {100 * fraction:5.1f}%")
        if stage == "done":
            sys.stderr.write("\n")
        state["stage"] = stage
        sys.stderr.flush()

    return show


# --- limb, track, encounter --------------------------------------------------------------------------------

EPOCH_TYPES = {"epoch": _jyear, "start": _jyear, "end": _jyear, "tc": _jyear}


def _run_limb(args):
    from core.physics.encounter import limb_table

    rows = limb_table()
    if args.json:
        return _print_json(rows)
    print("Grazing-ray deflection 4 GM/(c^2 R) (study constants: planet GM, mean radius)")
    print(f"{'body':<10}{'GM [km^3/s^2]':>18}{'R [km]':>12}{'deflection [mas]':>20}")
    for r in rows:
        print(f"{r['body']:<10}{r['gm_km3_s2']:>18.6e}{r['radius_km']:>12.0f}{r['limb_deflection_mas']:>20.3f}")


def _print_track_table(doc, every):
    print(f"{'t [JD TDB]':>14}{'k ra [deg]':>14}{'k dec [deg]':>13}{'n-k [mas]':>11}  closest body (psi deg)")
    for i in range(0, len(doc["t_jd"]), every):
        closest = min(doc["per_body"], key=lambda b: doc["per_body"][b]["psi_deg"][i])
        print(f"{doc['t_jd'][i]:>14.4f}{doc['k']['ra_deg'][i]:>14.8f}{doc['k']['dec_deg'][i]:>13.8f}"
              f"{doc['deflection_mas'][i]:>11.4f}  {closest} ({doc['per_body'][closest]['psi_deg'][i]:.3f})")


def _print_warnings(doc):
    for warning in doc.get("warnings", []):
        print(f"warning: {warning}", file=sys.stderr)


def _run_track(args):
    from app.schemas import TrackQuery
    from core.physics.encounter import track

    query = _validated(TrackQuery, model_fields(args, TrackQuery))
    doc = track(query.ra, query.dec, query.parallax, query.pmra, query.pmdec, query.epoch, query.start, query.end,
                step_days=query.step_days, bodies=tuple(query.bodies.split(",")), observer=query.observer)
    _print_warnings(doc)
    if args.json:
        return _print_json(doc)
    print(f"Track of the source at ra={query.ra} deg, dec={query.dec} deg with deflection by "
          f"{query.bodies.replace(',', ', ')}, seen by the {doc['observer']} observer")
    _print_track_table(doc, max(1, len(doc["t_jd"]) // 40))
    print(f"max deflection: {max(doc['deflection_mas']):.4f} mas")


def _run_encounter(args):
    from app.schemas import EncounterQuery
    from core.physics.encounter import encounter

    fields = model_fields(args, EncounterQuery)
    query = _validated(EncounterQuery, {**fields, "body": fields.get("body", "jupiter").lower()})
    doc = encounter(query.body, query.tc, query.eps_ra, query.eps_dec, query.parallax, query.pmra, query.pmdec,
                    query.epoch, query.start, query.end, step_days=query.step_days, observer=query.observer)
    _print_warnings(doc)
    if args.json:
        return _print_json(doc)
    s = doc["source"]
    print(f"Close encounter with {query.body} at J{query.tc}: source ra={s['ra_deg']:.8f} deg, "
          f"dec={s['dec_deg']:.8f} deg ({doc['observer']} observer)")
    print(f"  psi(t_c)               {doc['psi_tc_arcsec']:10.3f} arcsec")
    print(f"  body radius at t_c     {doc['body_radius_tc_arcsec']:10.3f} arcsec")
    print(f"  deflection at t_c      {doc['deflection_tc_mas']:10.3f} mas")
    print(f"  peak deflection        {doc['peak_deflection_mas']:10.3f} mas")
    print(f"  time above 1 mas       {doc['days_above_1mas']:10.3f} days")
    print(f"  time above 0.1 mas     {doc['days_above_0p1mas']:10.3f} days")


# --- solve, study, analytic, compare -----------------------------------------------------------------------

# Options every run command adds by hand: they are not fields of the run's config.
RUN_EXCLUDE = ("extra_deflectors", "bodies")
BODY_SPEC_HELP = ("name=..,gm_km3_s2=..,a_au=..[,e=..,i_deg=..,node_deg=..,peri_deg=..,mean_anomaly_deg=..,"
                  "epoch_jd=..,radius_km=..] (heliocentric elements, ecliptic J2000) or name=..,gm_km3_s2=..,"
                  "spk_path=..,spk_target=NAIF")
BODY_HELP = "a user body, " + BODY_SPEC_HELP + "; in the generating model only"


def _add_run_io(p, default_out, json_help):
    p.add_argument("--max-sources", type=int, default=HIDDEN_MAX_SOURCES, help=argparse.SUPPRESS)
    p.add_argument("--out", default=default_out, help=f"output folder (default ./{default_out})")
    p.add_argument("--json", action="store_true", help=json_help)


def _scheduler(args):
    """The Dask scheduler address of --scheduler, else $GAIAREL_DASK_SCHEDULER, else None (in process)."""
    return args.scheduler or os.environ.get(DASK_SCHEDULER_VARIABLE) or None


def _add_cluster_options(p):
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help=f"run on this Dask scheduler, e.g. tcp://HOST:8786 (default ${DASK_SCHEDULER_VARIABLE}, "
                   "else in this process; docs/cluster.md)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="with --scheduler: wait for N workers; alone: start a local cluster of N worker processes")


def _add_extra_deflector(p, repeatable, help_text):
    p.add_argument("--extra-deflector", action="append" if repeatable else "store",
                   default=[] if repeatable else None, metavar="SPEC", help=help_text)
    p.add_argument("--body", action="append" if repeatable else "store", default=[] if repeatable else None,
                   metavar="SPEC", help=BODY_HELP + (" (repeatable)" if repeatable else ""))


def _report_run(args, doc):
    from core.products.compare import convergence_line, summary_lines

    if doc.get("converged") is False:
        print(convergence_line(doc), file=sys.stderr)
    if args.json:
        return _print_json(doc)
    print(f"run folder: {args.out}")
    print("\n".join(summary_lines(doc)))
    if doc.get("parallax_zero_point_note"):
        print(f"parallax zero-point: {doc['parallax_zero_point_note']}")


def _run_solve(args):
    from core.experiment.cluster import cluster_client
    from core.experiment.config import RunConfig
    from core.experiment.pipeline import run_pipeline

    fields = {**model_fields(args, RunConfig), "extra_deflectors": _extra_deflectors(args.extra_deflector),
              "bodies": _user_bodies(args.body)}
    config = _validated_run(RunConfig, fields, args.max_sources)
    with cluster_client(_scheduler(args), args.workers) as cluster:
        _report_run(args, run_pipeline(config, args.out, progress=progress_bar(), cluster=cluster))


def _number_list(kind, option):
    """argparse type of a comma-separated list of numbers ('auto' allowed for floats: None)."""
    def parse(text):
        try:
            return [None if kind is float and item.strip() == "auto" else kind(item) for item in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be comma-separated numbers, got {text!r}") from None
    return parse


def _run_convergence(args, config):
    from core.experiment.config import KNOT_SECONDS_RANGE
    from core.experiment.convergence import TABLE_KAPPA, run_convergence
    from core.products.compare import interval_text

    for knot in args.knots:
        if knot is not None and not KNOT_SECONDS_RANGE[0] <= knot <= KNOT_SECONDS_RANGE[1]:
            raise ValueError(f"--knots: each interval must lie within {KNOT_SECONDS_RANGE[0]:g}.."
                             f"{KNOT_SECONDS_RANGE[1]:g} s, got {knot:g}")
    primaries = args.primaries or [config.primary_sources]
    if min(primaries) < 1:
        raise ValueError(f"--primaries: each number must be at least 1, got {min(primaries)}")
    document = run_convergence(config, args.knots, primaries, args.out, progress=progress_bar())
    if args.json:
        return _print_json(document)
    print(f"convergence folder: {args.out} ({document['timings_s']['total']:.0f} s)")
    heads = "".join(f"{'E%(' + format(k, 'g') + ')':>9}{'95 %':>19}" for k in TABLE_KAPPA)
    print(f"{'missing':<24}{'knots [s]':>10}{'primaries':>10}{heads}{'max [uas]':>12}{'zp fit [uas]':>14}{'+-':>8}"
          f"{'rho_att':>8}")
    for row in document["rows"]:
        zp = row["fitted_zero_point_uas"]
        fitted = (f"{zp:>14.4f}{row['fitted_zero_point_sigma_uas']:>8.3f}"
                  f"{row['zero_point_correlation_with_attitude']:>8.3f}" if zp is not None
                  else f"{'not determined':>30}")
        print(f"{row['label']:<24}{row['knot_seconds']:>10.0f}{row['primary_sources']:>10}"
              + "".join(f"{e:>9.3f}{interval_text(ci):>19}" for e, ci in zip(row["E_percent"], row["E_percent_ci95"],
                                                                                strict=True))
              + f"{row['max_abs_error']:>12.4g}" + fitted)


def _run_study(args):
    from core.experiment.config import StudyConfig
    from core.experiment.study import run_study

    fields = {**model_fields(args, StudyConfig, exclude=("combinations",)),
              "extra_deflectors": _extra_deflectors(args.extra_deflector), "bodies": _user_bodies(args.body)}
    if args.combinations:
        fields["combinations"] = [[e.strip() for e in c.split("+") if e.strip()] for c in args.combinations]
    config = _validated_run(StudyConfig, fields, args.max_sources)
    if args.knots or args.primaries:
        args.knots = args.knots or [config.knot_seconds]
        return _run_convergence(args, config)
    from core.experiment.cluster import cluster_client

    with cluster_client(_scheduler(args), args.workers) as cluster:
        document = run_study(config, args.out, progress=progress_bar(), cluster=cluster)
    if args.json:
        return _print_json(document)
    print(f"study folder: {args.out} ({document['n_sources']} sources, {document['n_observations']} observations, "
          f"{document['timings_s']['total']:.0f} s)")
    _print_study_table(document)


def _print_study_table(document):
    """The study's E%(kappa) table with the Wilson 95 % interval under each value, max |error| and its source."""
    from core.products.compare import global_parameter_lines, interval_text

    print(f"{'missing':<24}" + "".join(f"{'E%(' + format(k, 'g') + ')':>19}" for k in document["kappa"])
          + f"{'max [uas]':>12}{'zp [uas]':>11}{'E% raw':>8}  solver")
    for row in document["rows"]:
        solver = "converged" if row["converged"] else "NOT converged"
        print(f"{row['label']:<24}" + "".join(f"{e:>19.3f}" for e in row["E_percent"])
              + f"{row['max_abs_error']:>12.3f}{row['parallax_zero_point_uas']:>11.4f}"
              f"{row['E_percent_raw'][0]:>8.2f}  {solver} ({row['iterations']} it.)")
        print(f"{'  95 % interval':<24}" + "".join(f"{interval_text(ci):>19}" for ci in row["E_percent_ci95"])
              + f"  max at source {row['max_abs_error_source_id']} ({row['max_abs_error_parameter']})")
        for line in global_parameter_lines(row.get("global_parameters", {})):
            print(f"  {line}")


def _run_analytic(args):
    from core.experiment.analytic import run_analytic
    from core.experiment.config import AnalyticConfig

    if sum(given is not None for given in (args.missing, args.extra_deflector, args.body)) > 1:
        raise ValueError("--missing: give one of --missing BODY, --extra-deflector SPEC or --body SPEC")
    fields = model_fields(args, AnalyticConfig, exclude=("missing",))
    if args.extra_deflector:
        fields.update(extra_deflectors=_extra_deflectors([args.extra_deflector]), missing=[])
    elif args.body:
        fields.update(bodies=_user_bodies([args.body]), missing=[])
    elif args.missing is not None:
        fields["missing"] = [args.missing]
    config = _validated_run(AnalyticConfig, fields, args.max_sources)
    _report_run(args, run_analytic(config, args.out, progress=progress_bar()))


def _run_compare(args):
    from core.products.compare import compare_runs, format_comparison
    from core.products.runfolder import load_run

    if args.top < 1:
        raise ValueError(f"--top must be at least 1, got {args.top}")
    for option, folder in (("RUN_A", args.run_a), ("RUN_B", args.run_b)):
        try:
            load_run(folder)
        except ValueError as exc:
            raise ValueError(f"{option}: {exc}") from None
    doc = compare_runs(args.run_a, args.run_b, args.top)
    if args.json:
        return _print_json(doc)
    print("\n".join(format_comparison(doc)))


# --- select, cross-section --------------------------------------------------------------------------------

def _run_select(args):
    from core.experiment.selection import SelectionConfig, run_selection

    fields = {**model_fields(args, SelectionConfig, exclude=("bodies",)), "bodies": _user_bodies(args.body)}
    config = _validated(SelectionConfig, fields)
    doc = run_selection(config, progress=progress_bar())
    if args.json:
        return _print_json(doc)
    print(f"Bodies a model must contain for errors < {config.accuracy_uas:g} uas in all but {doc['limit_percent']:g} % "
          f"of the sources ({config.scenario} mission, {doc['n_sources']} sources, analytic model)")
    from core.products.compare import interval_text

    print(f"zero-point {doc['zero_point']} in every E% and max |error|")
    print(f"{'body':<12}{'GM [km^3/s^2]':>16}{'E% alone':>10}{'95 % interval':>22}{'max [uas]':>12}")
    for row in doc["ranking"]:
        mark = "  borderline" if row["borderline"] else ""
        print(f"{row['name']:<12}{row['gm_km3_s2']:>16.6g}{row['E_percent']:>10.3f}"
              f"{interval_text(row['E_percent_ci95']):>22}{row['max_abs_error_uas']:>12.4g}{mark}")
    proof = "minimal" if doc["minimal_proven"] else "not proven minimal"
    print(f"selected ({proof}): {', '.join(doc['selected']) or 'none'}; E% of the rest: {doc['E_percent_left']:.3f} "
          f"{interval_text(doc['E_percent_left_ci95'])}")
    print(doc["support"]["statement"])
    for row in doc["confirmation"]:
        print(f"global solve ({row['n_sources']} sources) without {row['name']}: E% {row['solve_E_percent']:.3f} "
              f"{interval_text(row['solve_E_percent_ci95'])} vs analytic {row['analytic_E_percent']:.3f}: "
              f"{row['action']}")
    if doc["changed_by_confirmation"]:
        print("the global solve changed the selection")
    if doc["confirmation_note"]:
        print(doc["confirmation_note"])


def _run_cross_section(args):
    from core.experiment.cross_section import CrossSectionConfig, run_cross_section

    fields = model_fields(args, CrossSectionConfig, exclude=("user_body",))
    if args.user_body:
        fields["user_body"] = _user_bodies([args.user_body], "--user-body")[0]
    doc = run_cross_section(_validated(CrossSectionConfig, fields))
    if args.json:
        return _print_json(doc)
    print(f"Cross section of {doc['body']} at {doc['level_uas']:g} uas ({doc['config']['scenario']} mission)")
    print(f"  2 m / |x_oB|            {doc['two_m_over_d_uas']['min']:.4g} .. {doc['two_m_over_d_uas']['max']:.4g} uas")
    print(f"  cap radius psi_L        {doc['cap_radius_deg']['min']:.4g} .. {doc['cap_radius_deg']['max']:.4g} deg")
    resolved = "" if doc["resolved"] else " (not resolved: the band estimate is the better figure)"
    print(f"  sky fraction            {100 * doc['sky_fraction']:.4g} %{resolved}")
    print(f"  swept-band estimate     {100 * doc['band_estimate_fraction']:.4g} %")
    print(f"  catalogue fraction      {100 * doc['catalog_fraction']:.4g} % of {doc['n_catalog_sources']} sources")


def _run_lens(args):
    from core.experiment.config import parse_spec, validated_spec
    from core.experiment.star_lensing import StarLensingConfig, UserStar, run_star_lensing
    from core.vocabulary import PARAMETERS

    fields = model_fields(args, StarLensingConfig, exclude=("star",))
    if args.star:
        fields["star"] = validated_spec(UserStar, parse_spec(args.star, UserStar.model_fields, "--star", ("name",)),
                                        "--star")
    doc = run_star_lensing(_validated(StarLensingConfig, fields), progress=progress_bar())
    if args.json:
        return _print_json(doc)
    lens, source = doc["lens"], doc["source"]
    distance = "infinity" if source["distance_pc"] is None else f"{source['distance_pc']:g} pc"
    print(f"{lens['name']} ({lens['mass_msun']:.4g} M_sun at {lens['distance_pc']:.4g} pc, theta_E "
          f"{lens['einstein_radius_arcsec']:.4g}\") lensing a source {source['offset_arcsec']:g}\" away at {distance}")
    if not doc["weak_field"]:
        print(f"  warning: {doc['closest_component_einstein_radii']:.3g} Einstein radii from a component: GREM's "
              "weak-field deflection overestimates the major-image shift")
    shift = doc["point_lens_shift_uas"]
    print(f"  point-lens shift (barycentric)  east {shift['east']:.4g}  north {shift['north']:.4g} uas")
    deflection = doc["deflection"]
    print(f"  deflection over the mission     {deflection['min_uas']:.4g} .. {deflection['max_uas']:.4g} uas "
          f"(varies by {deflection['variation_uas']:.4g} uas; {source['n_transits']} transits)")
    print(f"  {'errors':<14}" + "".join(f"{name:>15}" for name in PARAMETERS))
    for model, errors in doc["errors"].items():
        values = ("".join(f"{errors[name]:>15.5g}" for name in PARAMETERS) if errors
                  else "  not solvable (too few transits)")
        print(f"  {model:<14}" + values)


# --- serve, precompute -------------------------------------------------------------------------------------

def _run_serve(args):
    from app.cli_serve import serve

    serve(host=args.host, port=args.port)


def _run_precompute(args):
    from app.precompute import precompute

    if args.only == []:
        raise ValueError("--only: give at least one effect (default: every effect)")
    precompute(Path(args.out), sources=args.sources, start=args.start, end=args.end, only=args.only,
               top=args.top_sources, seed=args.seed, primary_sources=args.primary_sources,
               keep_full=args.keep_full and Path(args.keep_full), argv=args.command_line, progress=progress_bar())


def _add_precompute(sub, argv):
    from app.precompute import DEFAULT_SOURCES, DEFAULT_TOP_SOURCES
    from app.settings import PACKAGED_STATIC_RUNS_DIR

    p = sub.add_parser("precompute", help="regenerate the shipped study and analytic run (package data, "
                       "app/data/runs)")
    p.add_argument("--sources", type=int, default=DEFAULT_SOURCES,
                   help=f"sources of the uniform catalogue (default {DEFAULT_SOURCES})")
    p.add_argument("--out", default=str(PACKAGED_STATIC_RUNS_DIR),
                   help="folder replaced by the shipped runs (default: the package's app/data/runs)")
    p.add_argument("--only", type=lambda text: [n.strip() for n in text.split(",") if n.strip()], default=None,
                   help="comma-separated effects to refit (default: every effect, and the shipped minor bodies and "
                   "star lens added); the fictitious deflector and the analytic Jupiter run are always computed")
    p.add_argument("--start", default=None, help="start of the observations, ISO TDB (default 2014-01-01T00:00)")
    p.add_argument("--end", default=None, help="end of the observations, ISO TDB (default 2019-01-01T00:00)")
    p.add_argument("--seed", type=int, default=0, help="catalogue and primaries seed (default 0)")
    p.add_argument("--primary-sources", type=int, default=None,
                   help="at most this many sources determine the attitude (default 200000; fewer need less memory)")
    p.add_argument("--top-sources", type=int, default=DEFAULT_TOP_SOURCES,
                   help=f"per-source errors shipped per run: the most affected (default {DEFAULT_TOP_SOURCES})")
    p.add_argument("--keep-full", default=None, metavar="DIR",
                   help="also keep the full run folders (every source) in DIR")
    p.set_defaults(run=_run_precompute, command_line=list(sys.argv[1:] if argv is None else argv))


def _shipped_folder(name: str) -> Path:
    """A run folder given as a path, or a shipped run by its id (truncations-jupiter, analytic-jupiter)."""
    from app.precompute import STUDY_NAME
    from app.settings import PACKAGED_STATIC_RUNS_DIR

    if Path(name).is_dir():
        return Path(name)
    prefix = f"{STUDY_NAME}-"
    shipped = PACKAGED_STATIC_RUNS_DIR / (f"{STUDY_NAME}/{name[len(prefix):]}" if name.startswith(prefix) else name)
    if not (shipped / "stats.json").is_file():
        raise ValueError(f"RUN: {name!r} is neither a run folder nor a shipped run (truncations-<label>, "
                         "analytic-jupiter)")
    return shipped


def _run_reproduce(args):
    from app.reproduce import format_report, reproduce

    document = reproduce(_shipped_folder(args.run_folder), progress=progress_bar(), keep=args.keep and Path(args.keep))
    print(json.dumps(document, indent=1) if args.json else format_report(document))
    if not document["ok"]:
        raise NotReproduced


def _add_reproduce(sub):
    p = sub.add_parser("reproduce", help="recompute a shipped run (or any run folder) from its recorded config and "
                       "compare: E%% to 1e-4 points, maps and errors to 1e-4 uas")
    p.add_argument("run_folder", metavar="RUN", help="a run folder, or a shipped run id (truncations-jupiter, "
                   "analytic-jupiter)")
    p.add_argument("--keep", default=None, metavar="DIR", help="keep the recomputed run folder in DIR")
    p.add_argument("--json", action="store_true", help="print the comparison document")
    p.set_defaults(run=_run_reproduce)


# --- the parser --------------------------------------------------------------------------------------------

def build_parser(argv=None):
    """The argument parser with every command (`argv` is recorded by precompute as provenance)."""
    from app.schemas import EncounterQuery, TrackQuery
    from core.experiment.config import AnalyticConfig, RunConfig, StudyConfig

    parser = _Parser(prog="gaiarel", description="Gaia relativity model and catalogue-error experiments")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("limb", help="limb-deflection table of the Sun and giant planets")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=_run_limb)

    p = sub.add_parser("track", help="one source's path on the sky for k and n")
    add_model_options(p, TrackQuery, types_=EPOCH_TYPES)
    p.add_argument("--json", action="store_true", help="print the JSON document instead of a table")
    p.set_defaults(run=_run_track)

    p = sub.add_parser("encounter", help="construct a close encounter with a body and track the source")
    add_model_options(p, EncounterQuery, types_=EPOCH_TYPES)
    p.add_argument("--json", action="store_true", help="print the JSON document instead of a table")
    p.set_defaults(run=_run_encounter)

    extra_help = "mass_mjup=..,x_au=..,y_au=..,z_au=..[,vx_kms=..] in the generating model only"
    p = sub.add_parser("solve", help="the catalogue-error experiment: full-model data fitted with a truncated model")
    add_model_options(p, RunConfig, exclude=RUN_EXCLUDE)
    _add_extra_deflector(p, True, extra_help + " (repeatable)")
    _add_cluster_options(p)
    _add_run_io(p, "gaiarel-run", "print stats.json")
    p.set_defaults(run=_run_solve)

    p = sub.add_parser("study", help="every truncation of the model refitted on one set of observations")
    add_model_options(p, StudyConfig, exclude=(*RUN_EXCLUDE, "missing", "mode"),
                      flags={"combinations": "--combination"}, repeatable=("combinations",))
    _add_extra_deflector(p, True, extra_help + "; each adds a row fitted with FULL (repeatable)")
    _add_cluster_options(p)
    p.add_argument("--knots", type=_number_list(float, "--knots"), default=None, metavar="S1,S2,...",
                   help="convergence study: refit the study for each attitude knot interval (s; 'auto' for the "
                   "automatic one), writing convergence.json and .csv (docs/solver.md)")
    p.add_argument("--primaries", type=_number_list(int, "--primaries"), default=None, metavar="N1,N2,...",
                   help="convergence study: and for each number of primary sources (default: --primary-sources)")
    _add_run_io(p, "gaiarel-study", "print study.json (convergence.json with --knots)")
    p.set_defaults(run=_run_study)

    p = sub.add_parser("analytic", help="the simplified analytic error model of one missing deflector (no attitude)")
    add_model_options(p, AnalyticConfig, exclude=(*RUN_EXCLUDE, "model"), flags={"retarded_time": "--no-retarded"})
    _add_extra_deflector(p, False, "instead of --missing: mass_mjup=..,x_au=..,y_au=..,z_au=..[,vx_kms=..], "
                         "in truth only")
    _add_run_io(p, "gaiarel-analytic", "print stats.json")
    p.set_defaults(run=_run_analytic)

    p = sub.add_parser("compare", help="two run folders side by side (statistics and the most affected sources)")
    p.add_argument("run_a", metavar="RUN_A", help="run folder A (stats.json, errors.fits)")
    p.add_argument("run_b", metavar="RUN_B", help="run folder B")
    p.add_argument("--top", type=int, default=10, help="number of most affected sources listed (default 10)")
    p.add_argument("--json", action="store_true", help="print the comparison document")
    p.set_defaults(run=_run_compare)

    p = sub.add_parser("serve", help="start the job service: API under /api, OpenAPI docs at /docs, dashboard at /")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.set_defaults(run=_run_serve)

    from core.experiment.selection import SelectionConfig

    p = sub.add_parser("select", help="the minimal set of bodies a model must contain for accuracy E and fraction F")
    add_model_options(p, SelectionConfig, exclude=("bodies",))
    p.add_argument("--body", action="append", default=[], metavar="SPEC",
                   help="a further candidate: " + BODY_SPEC_HELP + " (repeatable)")
    p.add_argument("--json", action="store_true", help="print the selection document")
    p.set_defaults(run=_run_select)

    from core.experiment.cross_section import CrossSectionConfig

    p = sub.add_parser("cross-section", help="2m/|x_oB| and the fraction of sky and catalogue a body deflects beyond a "
                       "level at least once")
    add_model_options(p, CrossSectionConfig, exclude=("user_body",))
    p.add_argument("--user-body", default=None, metavar="SPEC", help="instead of --body: " + BODY_SPEC_HELP)
    p.add_argument("--json", action="store_true", help="print the cross-section document")
    p.set_defaults(run=_run_cross_section)

    from core.experiment.star_lensing import StarLensingConfig

    p = sub.add_parser("lens", help="a nearby star lensing one background source: deflection over the mission and "
                       "the errors it causes (analytic model and fixed-attitude solve)")
    add_model_options(p, StarLensingConfig, exclude=("star",))
    p.add_argument("--star", default=None, metavar="SPEC", help="instead of --lens: name=..,ra_deg=..,dec_deg=..,"
                   "mass_msun=..,distance_pc=..")
    p.add_argument("--json", action="store_true", help="print the lensing document")
    p.set_defaults(run=_run_lens)

    _add_precompute(sub, argv)
    _add_reproduce(sub)
    return parser


def main(argv=None):
    """Parse and run a command; returns the exit status (0 ok, 1 not reproduced, 2 bad input, 130 interrupted)."""
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
        args.run(args)
    except UsageError as exc:
        print(str(exc).replace("\n", " "), file=sys.stderr)
        return 2
    except FieldError as exc:
        print(f"gaiarel: error: {option_name(exc.field)}: {exc.message}".replace("\n", " "), file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"gaiarel: error: {exc}".replace("\n", " "), file=sys.stderr)
        return 2
    except NotReproduced:
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


def console():
    """Console-script wrapper: exit with main()'s status."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    console()
