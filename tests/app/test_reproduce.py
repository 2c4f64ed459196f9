"""`gaiarel reproduce`: a run folder written by `gaiarel precompute` recomputed from its recorded config agrees
with itself to the documented tolerances, and a change beyond them is reported."""

import json
import shutil

import healpy as hp
import numpy as np
import pytest

from app.cli import main
from app.precompute import ANALYTIC_NAME, STUDY_NAME
from app.reproduce import E_PERCENT_TOLERANCE_POINTS, MAP_TOLERANCE_UAS, reproduce
from core.products import runfolder


@pytest.fixture(scope="module")
def shipped_jupiter(small_precompute):
    out, _ = small_precompute
    return out / STUDY_NAME / "jupiter"


def test_a_shipped_truncation_is_reproduced_within_the_tolerances(shipped_jupiter):
    document = reproduce(shipped_jupiter)
    assert document["ok"], document["checks"]
    quantities = {check["quantity"] for check in document["checks"]}
    assert {"E_percent", "E_percent_raw", "map dec_uas", "errors d_parallax_uas"} <= quantities
    for check in document["checks"]:
        assert check["max_difference"] <= max(check["tolerance"], 1e-3), check  # float32 maps: half a spacing


def test_the_analytic_run_is_reproduced(small_precompute):
    out, _ = small_precompute
    assert reproduce(out / ANALYTIC_NAME)["ok"]


def _tampered(source, tmp_path, e_percent_change=0.0, map_change_uas=0.0):
    copy = tmp_path / "tampered"
    shutil.copytree(source, copy)
    stats = runfolder.read_stats(copy)
    stats["E_percent"][1] += e_percent_change
    runfolder.stats_path(copy).write_text(json.dumps(stats))
    path = runfolder.map_path(copy, "parallax_uas")
    values = hp.read_map(path, dtype=None)
    seen = np.flatnonzero(values != hp.UNSEEN)
    values[seen[0]] += map_change_uas
    hp.write_map(path, values, dtype=values.dtype, overwrite=True)
    return copy


def test_a_change_beyond_the_tolerances_is_reported(shipped_jupiter, tmp_path):
    copy = _tampered(shipped_jupiter, tmp_path, e_percent_change=3 * E_PERCENT_TOLERANCE_POINTS,
                     map_change_uas=30 * MAP_TOLERANCE_UAS)
    document = reproduce(copy)
    failed = {check["quantity"] for check in document["checks"] if not check["ok"]}
    assert not document["ok"] and failed == {"E_percent", "map parallax_uas"}


def test_the_command_exits_0_when_reproduced_and_1_when_not(shipped_jupiter, tmp_path, capsys):
    assert main(["reproduce", str(shipped_jupiter)]) == 0
    assert "reproduced" in capsys.readouterr().out
    copy = _tampered(shipped_jupiter, tmp_path, map_change_uas=1.0)
    assert main(["reproduce", str(copy), "--json"]) == 1
    document = json.loads(capsys.readouterr().out)
    assert [c["quantity"] for c in document["checks"] if not c["ok"]] == ["map parallax_uas"]


def test_an_unknown_run_exits_2_naming_it(capsys):
    assert main(["reproduce", "truncations-pluto"]) == 2
    assert "truncations-pluto" in capsys.readouterr().err
