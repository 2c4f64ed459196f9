"""Every benchmark script in bench/ imports and runs at its smallest size, so a documented bench command never
fails on import or on a renamed function. The figures are not checked (timings belong to the benchmarks), only
that each script prints its table with numbers in it. The scripts that need a Dask cluster or a browser run in
the slow tier."""

import importlib.util
import os
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
NUMBER = r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?"

# script -> (smallest arguments, a regular expression its output must match)
FAST = {
    "analytic.py": (["--sources", "300", "--limit-sources", "300", "--repeat", "1"],
                    rf"\(a\)\s+300 sources\s+\d+ transits:\s+{NUMBER} s.*\n\(c\)\s+300 sources"),
    "field_stars.py": (["--sources", "300"], rf"\| 0\.1 \| {NUMBER} \|"),
    "grem.py": (["--sizes", "2000", "--repeats", "1"], rf"\s+2000\s+monopoles\s+{NUMBER}\s+{NUMBER}"),
    "noise_floor.py": (["--sources", "300", "--bodies", "100"], rf"ceres: largest error {NUMBER} uas"),
    "selection_table.py": (["--sources", "300", "--scenarios", "nominal"], r"\| jupiter \| [\d.]+ \|"),
    "solve.py": (["--sources", "300"], rf"\s+300\s+\d+\s+{NUMBER}.*True\n"),
    "study_memory.py": (["600", "1"], rf'"peak_gb": {NUMBER}'),
    "transits.py": (["--sources", "300", "--years", "0.2"], r"transits per s\s+[\d,]+"),
    "truncations.py": (["--sources", "300", "--effects", "jupiter"], rf"jupiter\s+{NUMBER}\s+{NUMBER}"),
}
SLOW = {
    "cluster.py": (["--sources", "2000", "--workers", "1", "--chunks-per-worker", "1"],
                   rf"cluster / in-process wall: {NUMBER}"),
    "dashboard.py": (["--repeats", "1"], rf"Track: first plot\s+{NUMBER}"),
}
HELPERS = {"baseline.py"}  # imported by the others, no command of its own


def test_every_script_is_covered():
    assert {p.name for p in BENCH.glob("*.py")} == set(FAST) | set(SLOW) | HELPERS


@pytest.mark.parametrize("script", sorted({p.name for p in BENCH.glob("*.py")}))
def test_script_imports(script, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    spec = importlib.util.spec_from_file_location(f"bench_{script[:-3]}", BENCH / script)
    spec.loader.exec_module(importlib.util.module_from_spec(spec))


def _run(script, args, pattern, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [str(BENCH / script), *args])
    monkeypatch.syspath_prepend(str(BENCH))
    runpy.run_path(str(BENCH / script), run_name="__main__")
    out = capsys.readouterr().out
    assert re.search(pattern, out), out


@pytest.mark.parametrize("script", sorted(FAST))
def test_script_runs_at_its_smallest_size(script, monkeypatch, capsys):
    _run(script, *FAST[script], monkeypatch, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SLOW))
def test_cluster_and_browser_scripts_run_at_their_smallest_size(script):
    """In a process of their own: Playwright's sync API refuses to start where one already runs (the browser
    tests' session), and a cluster wants its own process anyway."""
    args, pattern = SLOW[script]
    env = {**os.environ, "PYTHONPATH": str(BENCH.parent)}
    out = subprocess.run([sys.executable, str(BENCH / script), *args], capture_output=True, text=True, env=env,
                         cwd=BENCH.parent, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert re.search(pattern, out.stdout), out.stdout
