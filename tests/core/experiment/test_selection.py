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
    confirm_selection,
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


def test_the_confirmation_solves_the_whole_set_left_out():
    """One global solve with every left-out body missing together; where it agrees the selection stands, the
    analytic E% of that set is set beside it, and the answer states its support (sources, interval)."""
    config = SelectionConfig(accuracy_uas=1.0, fraction=0.003, candidates=["jupiter", "saturn", "neptune"],
                             confirm_sources=2000, **SMALL)
    document = run_selection(config)
    first = document["confirmation"][0]
    analytic_left_out = [n for n in ["jupiter", "saturn", "neptune"] if n not in first["left_out"]]
    assert set(first["left_out"]) | set(analytic_left_out) == {"jupiter", "saturn", "neptune"}
    assert first["n_sources"] == 2000 and first["solve_E_percent_ci95"][0] <= first["solve_E_percent"]
    for row in document["confirmation"]:
        assert row["agree"] == (row["solve_E_percent"] <= 100 * config.fraction)
    assert document["support"]["n_sources"] == document["n_sources"]
    lo, hi = document["E_percent_left_ci95"]
    assert lo <= document["E_percent_left"] <= hi


def test_a_disagreeing_confirmation_changes_the_selection():
    """Constructed case: the analytic errors say nothing is needed (b, c below E), a stand-in solve says the set
    left out fails while b is in it: the confirmation adds b (the largest analytic E% left out) and stops when the
    solve agrees."""
    evaluator = synthetic_evaluator({"a": 2.0, "b": 0.6, "c": 0.3})
    selected, _ = greedy_selection(evaluator, limit_percent=0.0)
    assert selected == ["a"]
    config = SelectionConfig(accuracy_uas=1.0, fraction=0.01, candidates=["jupiter"])
    solves = []

    def solve(left_out):
        solves.append(list(left_out))
        return (50.0 if "b" in left_out else 0.0), [40.0, 60.0], 10

    chosen, rows, changed = confirm_selection(config, evaluator, selected, [], 1.0, solve=solve)
    assert chosen == ["a", "b"] and changed
    assert solves == [["b", "c"], ["c"]]
    assert [r["agree"] for r in rows] == [False, True] and "b added" in rows[0]["action"]


def test_an_agreeing_confirmation_drops_a_borderline_body_it_does_not_need():
    evaluator = synthetic_evaluator({"a": 2.0, "b": 1.5, "c": 0.3})
    config = SelectionConfig(accuracy_uas=1.0, fraction=0.01, candidates=["jupiter"])

    def solve(left_out):
        return (50.0 if "a" in left_out else 0.0), [0.0, 1.0], 10

    chosen, rows, changed = confirm_selection(config, evaluator, ["a", "b"], ["b"], 1.0, solve=solve)
    assert chosen == ["a"] and changed and rows[-1]["action"].startswith("b left out too: not needed")


def test_the_zero_point_convention_holds_for_the_ranking():
    """One convention for E% and max |error|: a pure parallax offset is an error when kept, none when removed."""
    n = 2000
    rng = np.random.default_rng(1)
    catalog = Catalog("t", np.arange(n), rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n)),
                      np.ones(n), np.zeros(n), np.zeros(n))
    errors = {"offset": np.zeros((n, 5))}
    errors["offset"][:, 2] = 3.0
    removed = Evaluator(errors, catalog, np.ones(n, bool), 1.0, "removed")
    kept = Evaluator(errors, catalog, np.ones(n, bool), 1.0, "kept")
    assert removed.e_percent(["offset"]) == 0.0 and removed.max_abs_uas("offset") == pytest.approx(0.0, abs=1e-12)
    assert kept.e_percent(["offset"]) == 100.0 and kept.max_abs_uas("offset") == 3.0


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
