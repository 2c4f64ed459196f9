"""A recorded config is read with the values its run used for the options it predates (core.experiment.config)."""

import json
from pathlib import Path

from core.experiment.config import AnalyticConfig, RunConfig, recorded_config

# stats.json of two runs shipped before the observer and global-parameter options (precompute of 2026-12-15)
BEFORE = Path(__file__).parents[2] / "data" / "before-observer"


def test_a_run_made_before_the_options_is_read_with_the_observer_and_knots_it_used():
    stats = json.loads((BEFORE / "truncations-jupiter-stats.json").read_text())
    assert "observer" not in stats["config"] and stats["config"]["knot_seconds"] is None
    config = RunConfig.model_validate(recorded_config(stats))
    assert config.observer == "sun-earth-line" and config.global_parameters == []
    assert config.knot_seconds == stats["knot_seconds"]
    analytic = json.loads((BEFORE / "analytic-jupiter-stats.json").read_text())
    assert AnalyticConfig.model_validate(recorded_config(analytic)).observer == "sun-earth-line"


def test_a_fresh_config_is_kept_as_recorded():
    config = RunConfig(sources=10, knot_seconds=1800.0).model_dump(mode="json")
    stats = {"config": config, "knot_seconds": 1800.0}
    assert recorded_config(stats) == config
    assert RunConfig.model_validate(recorded_config(stats)).observer == "lissajous-l2"
