"""A shipped minor body as the missing deflector of the analytic model (gaiarel analytic --missing ceres)."""

import json

import pytest

from app.cli import main
from core.experiment.config import AnalyticConfig
from core.physics.minor_bodies import shipped_minor_bodies
from core.vocabulary import MINOR_BODY_NAMES

SMALL = ["--sources", "2000", "--catalog", "uniform", "--start", "2014-01-01T00:00", "--end", "2015-01-01T00:00"]


def test_the_vocabulary_names_the_shipped_bodies():
    assert tuple(shipped_minor_bodies()) == MINOR_BODY_NAMES
    assert AnalyticConfig(missing=["ceres"]).missing == ["ceres"]


def test_ceres_left_out_is_a_tiny_error_next_to_jupiter(tmp_path, capsys):
    docs = {}
    for body in ("ceres", "jupiter"):
        assert main(["analytic", *SMALL, "--missing", body, "--out", str(tmp_path / body), "--json"]) == 0
        docs[body] = json.loads(capsys.readouterr().out)
    ceres, jupiter = docs["ceres"], docs["jupiter"]
    assert ceres["deflector"] == {"name": "ceres", "gm_km3_s2": shipped_minor_bodies()["ceres"].gm_km3_s2}
    assert ceres["n_sources"] == jupiter["n_sources"] and ceres["n_observations"] > 0
    # GM(Ceres) / GM(Jupiter) = 5e-7 and Ceres is never closer than ~1.6 au: far below 1e-3 of Jupiter's error
    assert 0 < ceres["max_abs_error"] < 1e-3 * jupiter["max_abs_error"]
    assert ceres["E_percent"] == [0.0] * len(ceres["kappa"])


def test_an_unknown_body_is_refused_naming_the_option(tmp_path, capsys):
    assert main(["analytic", *SMALL, "--missing", "vesta", "--out", str(tmp_path / "v")]) == 2
    assert capsys.readouterr().err.startswith("gaiarel: error: --missing")


@pytest.mark.parametrize("name", MINOR_BODY_NAMES)
def test_every_shipped_body_resolves_to_a_deflector(name):
    from core.physics.deflectors import named_deflectors
    from core.physics.ephemeris import default_ephemeris

    (deflector,) = named_deflectors(default_ephemeris(), name)
    assert deflector.name == name and deflector.gm_km3_s2 == shipped_minor_bodies()[name].gm_km3_s2
