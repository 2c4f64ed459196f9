"""The command line: in process through app.cli.main(argv) for every behaviour, and a few smoke tests through
the installed `gaiarel` console script, as scripts use it."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import build_parser, main, model_fields, option_name
from core.experiment.config import AnalyticConfig, RunConfig, StudyConfig

CONSOLE_SCRIPT = shutil.which("gaiarel", path=str(Path(sys.executable).parent)) or shutil.which("gaiarel")


def run(*args):
    """The installed console script in a subprocess."""
    assert CONSOLE_SCRIPT, "the gaiarel console script is not installed next to this Python"
    return subprocess.run([CONSOLE_SCRIPT, *args], capture_output=True, text=True, timeout=120)


class Result:
    def __init__(self, status, captured):
        self.returncode, self.stdout, self.stderr = status, captured.out, captured.err


@pytest.fixture
def gaiarel(capsys):
    """main(argv) in process; returns an object with returncode, stdout, stderr like subprocess.run."""
    def call(*args):
        status = main(list(args))
        return Result(status, capsys.readouterr())
    return call


# --- through the console script --------------------------------------------------------------------------

def test_console_script_lists_every_command():
    result = run("--help")
    assert result.returncode == 0
    for command in ("limb", "track", "encounter", "solve", "study", "analytic", "compare", "select", "cross-section",
                    "lens", "serve", "precompute"):
        assert command in result.stdout


def test_console_script_limb_json():
    result = run("limb", "--json")
    assert result.returncode == 0
    rows = json.loads(result.stdout)
    assert {r["body"] for r in rows} == {"sun", "jupiter", "saturn", "uranus", "neptune"}
    assert set(rows[0]) == {"body", "gm_km3_s2", "radius_km", "limb_deflection_mas"}


def test_console_script_bad_input_exits_2_with_one_line():
    result = run("solve", "--sources", "0")
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "--sources" in lines[0]


def test_console_script_solve_writes_the_run_folder(tmp_path):
    out = tmp_path / "run"
    result = run("solve", "--sources", "300", "--catalog", "uniform", "--start", "2014-01-01T00:00",
                 "--end", "2015-01-01T00:00", "--missing", "jupiter,saturn", "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["n_sources"] == 300 and doc["config"]["missing"] == ["jupiter", "saturn"]
    assert json.loads((out / "stats.json").read_text())["E_percent"] == doc["E_percent"]
    assert (out / "errors.fits").exists() and len(list((out / "maps").glob("*.fits"))) == 5


# --- options generated from the models -------------------------------------------------------------------

def _subcommand(name):
    parser = build_parser([])
    return next(a for a in parser._subparsers._group_actions if a.dest == "command").choices[name]


@pytest.mark.parametrize("command, model, renamed", [
    ("solve", RunConfig, {"extra_deflectors": "--extra-deflector", "bodies": "--body"}),
    ("study", StudyConfig, {"extra_deflectors": "--extra-deflector", "bodies": "--body",
                            "combinations": "--combination", "missing": None, "mode": None}),
    ("analytic", AnalyticConfig, {"extra_deflectors": "--extra-deflector", "bodies": "--body",
                                  "retarded_time": "--no-retarded", "model": None}),
])
def test_every_config_field_has_its_option(command, model, renamed):
    options = {o for action in _subcommand(command)._actions for o in action.option_strings}
    for field in model.model_fields:
        flag = renamed.get(field, option_name(field))
        if flag is not None:
            assert flag in options, f"{command} lacks {flag} for {model.__name__}.{field}"


@pytest.mark.parametrize("command, model", [("solve", RunConfig), ("study", StudyConfig),
                                            ("analytic", AnalyticConfig)])
def test_no_option_given_means_the_model_defaults(command, model):
    args = build_parser([]).parse_args([command])
    assert model.model_validate(model_fields(args, model, exclude=("combinations",))) == model()


def test_given_options_reach_the_config():
    args = build_parser([]).parse_args(["solve", "--sources", "1234", "--fix-attitude", "--knot-seconds", "900",
                                        "--sigma-ac-over-al", "2.5", "--missing", "sun,moon", "--mode", "iterative"])
    config = RunConfig.model_validate(model_fields(args, RunConfig))
    assert (config.sources, config.fix_attitude, config.knot_seconds, config.sigma_ac_over_al, config.missing,
            config.mode) == (1234, True, 900.0, 2.5, ["sun", "moon"], "iterative")


# --- in process ------------------------------------------------------------------------------------------

def test_limb_table_is_readable(gaiarel):
    result = gaiarel("limb")
    assert result.returncode == 0 and "1751.190" in result.stdout and "mas" in result.stdout


def test_track_json_has_the_documented_keys(gaiarel):
    result = gaiarel("track", "--ra", "19.834", "--dec", "34.678", "--parallax", "100", "--pmra", "68",
                     "--pmdec", "-57", "--epoch", "J2018.0", "--start", "2018.0", "--end", "2018.5", "--step-days", "5",
                     "--bodies", "sun,jupiter", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert set(doc) >= {"t_jd", "observer_km", "observer_kms", "k", "n", "deflection_mas", "per_body", "gm_km3_s2"}
    assert set(doc["per_body"]) == {"sun", "jupiter"}
    assert set(doc["per_body"]["jupiter"]) == {"psi_deg", "deflection_mas"}


def test_encounter_json(gaiarel):
    result = gaiarel("encounter", "--body", "jupiter", "--tc", "2014.4", "--eps-ra", "18", "--eps-dec", "18",
                 "--parallax", "92.3", "--pmra", "34", "--pmdec", "-21", "--epoch", "2014.0", "--start", "2014.0",
                 "--end", "2014.6", "--json")
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    for key in ("source", "psi_tc_arcsec", "body_radius_tc_arcsec", "peak_deflection_mas", "days_above_1mas"):
        assert key in doc
    assert abs(doc["psi_tc_arcsec"] - 25.456) < 1e-3


BASE = ["--parallax", "1", "--pmra", "0", "--pmdec", "0", "--epoch", "2015", "--start", "2015", "--end", "2016"]


@pytest.mark.parametrize("args, option", [
    (["track", "--ra", "0", "--dec", "95"] + BASE, "--dec"),
    (["track", "--ra", "0", "--dec", "0", "--bodies", "pluto"] + BASE, "--bodies"),
    (["track", "--ra", "0", "--dec", "0", "--parallax", "1", "--pmra", "0", "--pmdec", "0", "--epoch", "2015",
      "--start", "2016", "--end", "2015"], "--end"),
    (["track", "--ra", "0", "--dec", "0", "--parallax", "1", "--pmra", "0", "--pmdec", "0", "--epoch", "2015",
      "--start", "2015", "--end", "2070"], "--end"),
    (["track", "--ra", "zero", "--dec", "0"] + BASE, "--ra"),
    (["encounter", "--body", "pluto", "--tc", "2015.5", "--eps-ra", "1", "--eps-dec", "1"] + BASE, "--body"),
])
def test_bad_input_exits_2_with_one_line(gaiarel, args, option):
    result = gaiarel(*args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0]
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize("args, option", [
    (["--sources", "0"], "--sources"),
    (["--missing", "pluto"], "--missing"),
    (["--start", "2015-01-01T00:00", "--end", "2014-01-01T00:00"], "--end"),
    (["--end", "2070-01-01T00:00"], "--end"),
    (["--extra-deflector", "mass=3"], "--extra-deflector"),
    (["--body", "name=rock,a_au=2.5"], "--body"),  # no GM
    (["--body", "name=ceres,gm_km3_s2=1,a_au=2.5"], "--body"),  # a shipped body's name
    (["--body", "name=vesta,gm_km3_s2=17.3,spk_path=/nonexistent/vesta.bsp,spk_target=2000004"], "--body"),
    (["--mode", "fast"], "--mode"),
])
def test_solve_bad_options_exit_2(gaiarel, args, option):
    result = gaiarel("solve", *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0] and "Traceback" not in result.stderr


def test_solve_takes_shipped_and_user_bodies(gaiarel, tmp_path):
    result = gaiarel("solve", "--sources", "300", "--catalog", "uniform", "--end", "2014-07-01T00:00",
                     "--fix-attitude", "--missing", "alpha-cen,ceres", "--body",
                     "name=rock,gm_km3_s2=6.26e4,a_au=5.2,e=0.05,i_deg=1.3", "--out", str(tmp_path / "run"), "--json")
    assert result.returncode == 0, result.stderr
    config = json.loads(result.stdout)["config"]
    assert config["missing"] == ["alpha-cen", "ceres"] and [b["name"] for b in config["bodies"]] == ["rock"]
    assert config["bodies"][0]["a_au"] == 5.2 and config["bodies"][0]["radius_km"] == 0.0


# A refused run exits 2 before anything starts, naming the option and the limit.
@pytest.mark.parametrize("args, words", [
    (["--knot-seconds", "1"], "--knot-seconds: Input should be greater than or equal to 10"),
    (["--knot-seconds", "5e-324"], "--knot-seconds: Input should be greater than or equal to 10"),
    (["--sources", "100", "--start", "2014-01-01T00:00", "--end", "2015-01-01T00:00"],
     "--sources: ~4.98 observations per attitude knot interval"),
    (["--sources", "1"], "--sources: at least 10 sources"),
    (["--sources", "2000", "--end", "2014-01-01T00:01"], "--end: the period start..end is"),
    (["--start", "1899-07-29T00:00"], "--start: start must lie within 1899-08-28..2053-09-09"),
    (["--extra-deflector", "mass_mjup=1e30,x_au=0,y_au=0,z_au=100"], "--extra-deflector: extra deflector: mass_mjup"),
    (["--extra-deflector", "mass_mjup=1,x_au=1e300,y_au=0,z_au=0"], "x_au: the distance from the barycentre"),
    (["--extra-deflector", "mass_mjup=1,x_au=0,y_au=0,z_au=10,vx_kms=1e6"], "vx_kms: the speed is 1e+06 km/s"),
    (["--sources", "6000000"], "--sources: Input should be less than or equal to 5000000 (limit max_sources)"),
])
def test_solve_refusals_exit_2_in_process(tmp_path, capsys, args, words):
    assert_refused(capsys, ["solve", *args], tmp_path / "run", words)


def assert_refused(capsys, argv, out, words):
    """main(argv + --out out) exits 2 with one stderr line holding `words`, and writes nothing."""
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not out.exists()


def test_solve_that_stops_at_the_iteration_cap_says_so(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["solve", "--sources", "600", "--catalog", "uniform", "--end", "2015-01-01T00:00",
                 "--max-iterations", "2", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "did NOT converge" in captured.err and "2 iterations" in captured.err
    assert "did NOT converge" in captured.out  # also in the summary printed on stdout
    assert json.loads((out / "stats.json").read_text())["converged"] is False


@pytest.mark.parametrize("args, words", [
    (["--only", "pluto"], "--only.0: Input should be"),
    (["--only", "sun,sun"], "--only: each effect may be given once; repeated: sun"),
    (["--only", ""], "--only: give at least one effect to leave out"),
    (["--combination", "sun"], "each combination leaves at least two effects out"),
])
def test_study_refusals_exit_2_in_process(tmp_path, capsys, args, words):
    assert_refused(capsys, ["study", "--sources", "600", "--catalog", "uniform", "--end", "2015-01-01T00:00", *args],
                   tmp_path / "study", words)


def test_study_prints_its_table(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", "--sources", "600", "--catalog", "uniform", "--end", "2015-01-01T00:00",
                 "--only", "jupiter,earth", "--combination", "saturn+uranus", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for label in ("jupiter", "earth", "saturn+uranus"):
        assert any(line.startswith(label) and "converged" in line for line in printed.splitlines()), printed
    rows = json.loads((out / "study.json").read_text())["rows"]
    assert [r["label"] for r in rows] == ["jupiter", "earth", "saturn+uranus"]
    assert (out / "jupiter" / "stats.json").is_file() and (out / "study.csv").is_file()


def test_study_row_equals_a_separate_solve_through_the_cli(tmp_path):
    import numpy as np
    from astropy.table import Table

    common = ["--sources", "600", "--catalog", "uniform", "--end", "2015-01-01T00:00", "--seed", "5"]
    assert main(["study", *common, "--only", "jupiter,venus", "--out", str(tmp_path / "study")]) == 0
    for effect in ("jupiter", "venus"):
        assert main(["solve", *common, "--missing", effect, "--out", str(tmp_path / effect)]) == 0
        a, b = Table.read(tmp_path / "study" / effect / "errors.fits"), Table.read(tmp_path / effect / "errors.fits")
        for name in ("d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr"):
            assert np.nanmax(np.abs(np.asarray(a[name]) - np.asarray(b[name]))) < 1e-6


def test_solve_refuses_zero_workers(gaiarel, tmp_path):
    result = gaiarel("solve", "--sources", "600", "--catalog", "uniform", "--end", "2015-01-01T00:00",
                     "--workers", "0", "--out", str(tmp_path / "run"))
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and lines[0].startswith("gaiarel: error: --workers:")


@pytest.mark.slow
def test_solve_on_a_local_cluster_writes_the_same_errors(gaiarel, tmp_path):
    import numpy as np
    from astropy.table import Table

    common = ["solve", "--sources", "600", "--catalog", "uniform", "--end", "2015-01-01T00:00", "--seed", "4",
              "--global-parameters", "none"]  # a Dask cluster fits no global parameters
    assert gaiarel(*common, "--out", str(tmp_path / "here")).returncode == 0
    assert gaiarel(*common, "--workers", "2", "--out", str(tmp_path / "cluster")).returncode == 0
    a, b = Table.read(tmp_path / "here" / "errors.fits"), Table.read(tmp_path / "cluster" / "errors.fits")
    for name in ("d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr"):
        assert np.nanmax(np.abs(np.asarray(a[name]) - np.asarray(b[name]))) < 1e-6
