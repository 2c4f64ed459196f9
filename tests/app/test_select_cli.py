"""gaiarel select, gaiarel cross-section and gaiarel lens, in process through app.cli.main(argv)."""

import json

import pytest

from app.cli import build_parser, main, option_name
from core.experiment.cross_section import CrossSectionConfig, run_cross_section
from core.experiment.selection import SelectionConfig
from core.experiment.star_lensing import StarLensingConfig, UserStar, run_star_lensing

SMALL = ["--sources", "2000", "--catalog", "uniform"]


@pytest.fixture
def gaiarel(capsys):
    def call(*args):
        status = main(list(args))
        captured = capsys.readouterr()
        return status, captured.out, captured.err
    return call


def _options(command):
    parser = build_parser([])
    sub = next(a for a in parser._actions if getattr(a, "choices", None) and command in a.choices).choices[command]
    return {o for action in sub._actions for o in action.option_strings}


@pytest.mark.parametrize("command, model, renamed", [
    ("select", SelectionConfig, {"bodies": "--body"}),
    ("cross-section", CrossSectionConfig, {}),
    ("lens", StarLensingConfig, {}),
])
def test_every_config_field_has_its_option(command, model, renamed):
    options = _options(command)
    for field in model.model_fields:
        assert renamed.get(field, option_name(field)) in options, f"{command} lacks the option of {field}"


def test_select_json_selects_jupiter_and_never_a_tiny_body(gaiarel):
    status, out, _ = gaiarel("select", "--accuracy-uas", "1", "--fraction", "0.01", "--candidates",
                             "jupiter,saturn,mars", "--body", "name=tiny,gm_km3_s2=1e-6,a_au=2.5", *SMALL, "--json")
    assert status == 0
    doc = json.loads(out)
    assert "jupiter" in doc["selected"] and "tiny" not in doc["selected"]
    assert [r["name"] for r in doc["ranking"]][0] == "jupiter"
    assert doc["config"]["bodies"][0]["gm_km3_s2"] == 1e-6


def test_select_table_names_the_selected_set(gaiarel):
    status, out, _ = gaiarel("select", "--accuracy-uas", "1", "--fraction", "0.01", "--candidates", "jupiter",
                             *SMALL)
    assert status == 0
    assert "selected (minimal): jupiter" in out


@pytest.mark.parametrize("args, option", [
    (["--accuracy-uas", "1", "--fraction", "2"], "--fraction"),
    (["--accuracy-uas", "-1", "--fraction", "0.1"], "--accuracy-uas"),
    (["--accuracy-uas", "1", "--fraction", "0.1", "--body", "name=x,mass=2"], "--body"),
    (["--accuracy-uas", "1", "--fraction", "0.1", "--candidates", "pluto"], "--candidates"),
])
def test_select_bad_input_exits_2_naming_the_option(gaiarel, args, option):
    status, _, err = gaiarel("select", *args)
    assert status == 2 and option in err


def test_cross_section_json_equals_the_core_document(gaiarel):
    status, out, _ = gaiarel("cross-section", "--body", "saturn", "--level-uas", "100", *SMALL, "--json")
    assert status == 0
    doc = json.loads(out)
    core = run_cross_section(CrossSectionConfig(body="saturn", level_uas=100.0, sources=2000, catalog="uniform"))
    assert doc["sky_fraction"] == core["sky_fraction"] and doc["catalog_fraction"] == core["catalog_fraction"]


def test_cross_section_of_a_user_body(gaiarel):
    status, out, _ = gaiarel("cross-section", "--user-body", "name=rock,gm_km3_s2=50,a_au=2.7", "--level-uas", "0.1",
                             *SMALL, "--json")
    assert status == 0
    doc = json.loads(out)
    assert doc["body"] == "rock" and doc["config"]["body"] is None
    assert 0 < doc["band_estimate_fraction"] < 1e-3


def test_cross_section_bad_level_exits_2(gaiarel):
    status, _, err = gaiarel("cross-section", "--level-uas", "0")
    assert status == 2 and "--level-uas" in err


def test_lens_json_equals_the_core_document_and_a_table_is_printed(gaiarel):
    args = ["--star", "name=red-dwarf,ra_deg=120,dec_deg=-10,mass_msun=0.3,distance_pc=5", "--offset-arcsec", "2",
            "--end", "2014-07-01T00:00"]
    status, out, _ = gaiarel("lens", *args, "--json")
    assert status == 0
    core = run_star_lensing(StarLensingConfig(star=UserStar(name="red-dwarf", ra_deg=120.0, dec_deg=-10.0,
                                                            mass_msun=0.3, distance_pc=5.0),
                                              offset_arcsec=2.0, end="2014-07-01T00:00"))
    assert json.loads(out)["errors"] == core["errors"]
    status, out, _ = gaiarel("lens", *args)
    assert status == 0 and "red-dwarf (0.3 M_sun at 5 pc" in out and "parallax_uas" in out and "solve" in out


@pytest.mark.parametrize("args, option", [
    (["--star", "ra_deg=10"], "--star"),
    (["--source-distance-pc", "1"], "--source-distance-pc"),
    (["--offset-arcsec", "0"], "--offset-arcsec"),
])
def test_lens_bad_input_exits_2_naming_the_option(gaiarel, args, option):
    status, _, err = gaiarel("lens", *args)
    assert status == 2 and option in err
