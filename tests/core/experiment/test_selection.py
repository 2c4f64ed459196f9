"""The deflector selection: tiny bodies are never selected, Jupiter is for E = 1 uas and F = 1 %, the analytic
E% of one body is the analytic run's, the ranking agrees with the global solve on the borderline candidates,
and the greedy set is the smallest on constructed errors."""

import numpy as np
import pytest
from pydantic import ValidationError

from core.experiment.analytic import AnalyticConfig, run_analytic
from core.experiment.config import KeplerianBody, parse_user_body
from core.experiment.selection import (
    Evaluator,
    SelectionConfig,
    greedy_selection,
    run_selection,
    smallest_set,
)
from core.survey.catalog import Catalog

SMALL = {"sources": 3000, "catalog": "uniform", "seed": 2}


@pytest.fixture(scope="module")
def planets_1uas_1pct():
    tiny = KeplerianBody(name="tiny", gm_km3_s2=1e-6, radius_km=1.0, a_au=2.5, e=0.1, i_deg=5.0)
    config = SelectionConfig(accuracy_uas=1.0, fraction=0.01, bodies=[tiny],
                             candidates=["mercury", "venus", "earth", "mars", "jupiter", "saturn"], **SMALL)
    return run_selection(config)


def test_a_body_of_tiny_mass_is_never_selected(planets_1uas_1pct):
    assert "tiny" not in planets_1uas_1pct["selected"]
    tiny = next(r for r in planets_1uas_1pct["ranking"] if r["name"] == "tiny")
    assert tiny["E_percent"] == 0.0 and tiny["max_abs_error_uas"] < 1e-6


def test_jupiter_is_selected_for_1_uas_and_1_percent(planets_1uas_1pct):
    assert "jupiter" in planets_1uas_1pct["selected"]
    assert planets_1uas_1pct["E_percent_left"] <= 1.0
    assert planets_1uas_1pct["minimal_proven"]


def test_ranking_is_sorted_by_e_percent(planets_1uas_1pct):
    values = [r["E_percent"] for r in planets_1uas_1pct["ranking"]]
    assert values == sorted(values, reverse=True)
    assert planets_1uas_1pct["ranking"][0]["name"] == "jupiter"


def test_one_body_e_percent_is_the_analytic_runs(tmp_path):
    document = run_selection(SelectionConfig(accuracy_uas=3.0, fraction=0.01, candidates=["jupiter"], **SMALL))
    stats = run_analytic(AnalyticConfig(missing=["jupiter"], **SMALL), tmp_path / "run")
    assert document["ranking"][0]["E_percent"] == pytest.approx(stats["E_percent"][stats["kappa"].index(3.0)],
                                                                abs=1e-12)
    assert document["n_observations"] == stats["n_observations"]


def test_ranking_agrees_with_the_global_solve_on_the_borderline_cases():
    config = SelectionConfig(accuracy_uas=1.0, fraction=0.003, candidates=["jupiter", "saturn", "neptune"],
                             confirm_sources=2000, **SMALL)
    document = run_selection(config)
    borderline = [r["name"] for r in document["ranking"] if r["borderline"]]
    assert borderline and [c["name"] for c in document["confirmation"]] == borderline
    assert all(c["agree"] for c in document["confirmation"]), document["confirmation"]


def synthetic_evaluator(values_uas):
    """An Evaluator over 10 sources whose errors are one constant per body (ra column)."""
    n = 10
    catalog = Catalog("t", np.arange(n), np.linspace(0, 1, n), np.zeros(n), np.ones(n), np.zeros(n), np.zeros(n))
    errors = {}
    for name, value in values_uas.items():
        e = np.zeros((n, 5))
        e[:, 0] = value
        errors[name] = e
    return Evaluator(errors, catalog, np.ones(n, bool), accuracy_uas=1.0)


def test_greedy_adds_the_largest_contributors_and_stops_at_the_limit():
    evaluator = synthetic_evaluator({"a": 2.0, "b": 0.6, "c": 0.5, "d": 0.3})
    selected, steps = greedy_selection(evaluator, limit_percent=0.0)
    assert selected == ["a", "b"]  # left out: c + d = 0.8 < 1
    assert [s["E_percent_left"] for s in steps] == [100.0, 100.0, 0.0]
    assert smallest_set(evaluator, selected, 0.0) == (["a", "b"], True)


def test_cancelling_errors_let_a_smaller_set_suffice():
    evaluator = synthetic_evaluator({"a": 0.8, "b": 0.8, "c": -0.7})
    assert smallest_set(evaluator, ["a", "b"], 0.0) == ([], True)  # a + b + c = 0.9 < 1: nothing needed


def test_user_body_spec_and_repeated_names():
    body = parse_user_body("name=tiny,gm_km3_s2=1e-6,a_au=2.5")
    assert isinstance(body, KeplerianBody) and (body.name, body.gm_km3_s2, body.a_au) == ("tiny", 1e-6, 2.5)
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_user_body("name=tiny,mass=3")
    with pytest.raises(ValidationError, match="repeated: jupiter"):
        SelectionConfig(accuracy_uas=1.0, fraction=0.01, candidates=["jupiter", "jupiter"])


def test_the_selection_runs_the_scenarios_mission():
    nominal, extended = (run_selection(SelectionConfig(accuracy_uas=1.0, fraction=0.01, candidates=["jupiter"],
                                                       scenario=s, sources=300, catalog="uniform"))
                         for s in ("nominal", "extended"))
    assert extended["n_observations"] / nominal["n_observations"] == pytest.approx(3652.0 / 1826.0, rel=0.03)
    assert extended["scenario"]["end"] == "2024-01-01T00:00"
