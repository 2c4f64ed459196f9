"""Dashboard redraw timings in real headless Chromium against a real `gaiarel serve` with the shipped runs.

Times (s, median over --repeats fresh page loads): the first plot of each page after the page opens, a Track
input change, a Results parameter switch, a map nside change, a map frame change, a box-plot compare edit and,
on the Which bodies page, the default selection (14 candidates, 2000 gaia-bright sources) and cross section
(Jupiter at 10 µas, 20,000 sources), each computed by the API in the request.
Each time runs from the input (or the page load) until the browser holds the new plot data. Prints the table
and the load average (`uptime`); run it under `flock /tmp/gaiarel-bench.lock python bench/dashboard.py`.
Screenshots of each page at 1280x720 (full page) go to --shots (default test-output/), bench-*.png.
"""

import argparse
import os
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from app.settings import PACKAGED_STATIC_RUNS_DIR
from tests.app.conftest import REPO, LiveServer
from tests.e2e.helpers import (
    CHROMIUM_ARGS,
    JUPITER_RUN,
    figure_title_js,
    open_dashboard,
    open_tab,
    plot_data_js,
    select_option,
)

TIMEOUT_MS = 120_000


def _timed(action, wait) -> float:
    """Seconds from action() until wait() returns."""
    started = time.perf_counter()
    action()
    wait()
    return time.perf_counter() - started


def one_pass(browser, url, shots: Path | None) -> dict:
    """One fresh page: the timings of every step (s); screenshots of each page when `shots` is a folder."""
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    page = context.new_page()

    def changed(before):
        return lambda: page.wait_for_function(f"({plot_data_js()})() !== {before!r}", timeout=TIMEOUT_MS, polling=20)

    def titled(prefix):
        return lambda: page.wait_for_function(f"({figure_title_js()})({prefix!r})", timeout=TIMEOUT_MS, polling=20)

    def visible(selector, text=None):
        return lambda: page.locator(selector, has_text=text).first.wait_for(state="visible", timeout=TIMEOUT_MS)

    def click(selector):
        return lambda: page.locator(selector).click()

    def shot(name):
        if shots:
            page.screenshot(path=shots / f"bench-{name}.png", full_page=True)

    def select(selector, value):
        return lambda: page.locator(selector).select_option(value)

    times = {"Track: first plot": _timed(lambda: open_dashboard(page, url), lambda: None)}
    dec = page.locator(".gaiarel-track-dec input")
    dec.fill("-20")
    times["Track: input change"] = _timed(lambda: dec.press("Enter"), changed(page.evaluate(plot_data_js())))
    parallax = page.locator(".gaiarel-track-parallax input")
    parallax.fill("40")
    times["Track: parallax change"] = _timed(lambda: parallax.press("Enter"), changed(page.evaluate(plot_data_js())))
    shot("track")
    times["Encounter: first plot"] = _timed(lambda: open_tab(page, "Encounter"),
                                            visible(".gaiarel-encounter-plot canvas"))
    eps = page.locator(".gaiarel-encounter-eps-ra input")
    eps.fill("30")
    times["Encounter: input change"] = _timed(lambda: eps.press("Enter"), changed(page.evaluate(plot_data_js())))
    shot("encounter")
    times["Results: first map"] = _timed(lambda: open_tab(page, "Results"), visible(".gaiarel-sky-map canvas"))
    times["Results: run switch"] = _timed(lambda: select_option(page, ".gaiarel-results-run select", JUPITER_RUN),
                                          titled(f"{JUPITER_RUN}: parallax"))
    times["Results: parameter switch"] = _timed(select(".gaiarel-results-parameter select", "dec_uas"),
                                                titled(f"{JUPITER_RUN}: δ error"))
    times["Results: map nside 16"] = _timed(select(".gaiarel-results-nside select", "16"),
                                            titled(f"{JUPITER_RUN}: δ error [µas] (nside 16"))
    times["Results: map frame switch"] = _timed(select(".gaiarel-results-frame select", "ecliptic"),
                                                titled(f"{JUPITER_RUN}: δ error [µas] (nside 16, ecliptic"))
    times["Results: difference map"] = _timed(lambda: select_option(page, ".gaiarel-results-minus select", "saturn"),
                                              titled(f"{JUPITER_RUN}: δ error [µas], minus"))
    shot("results")
    times["Results: compare edit"] = _timed(
        lambda: page.locator(".gaiarel-results-compare .choices__button").first.click(),
                                            changed(page.evaluate(plot_data_js())))
    times["Effects: first table"] = _timed(lambda: open_tab(page, "Which effects matter"),
                                           visible(".gaiarel-effects-table .slick-row"))
    shot("effects")
    times["Runs: first table"] = _timed(lambda: open_tab(page, "Runs"), visible(".gaiarel-runs-table .slick-row"))
    shot("runs")
    times["Bodies: first form"] = _timed(lambda: open_tab(page, "Which bodies"),
                                         visible(".gaiarel-select-submit button"))
    times["Bodies: default selection"] = _timed(click(".gaiarel-select-submit button"),
                                                visible(".gaiarel-select-summary", "The model must contain"))
    times["Bodies: default cross section"] = _timed(click(".gaiarel-cross-submit button"),
                                                    visible(".gaiarel-cross-summary", "at least once"))
    shot("bodies")
    shared = f"{url}/?tab=results&run={JUPITER_RUN}&parameter=dec_uas&frame=ecliptic"
    times["Results: shared URL load"] = _timed(lambda: page.goto(shared),
                                               titled(f"{JUPITER_RUN}: δ error [µas] (nside 64, ecliptic"))
    context.close()
    return times


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--shots", type=Path, default=REPO / "test-output", help="folder of the screenshots")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="gaiarel-bench-dashboard-"))
    server = LiveServer(tmp / "data", {"GAIAREL_STATIC_RUNS_DIR": str(PACKAGED_STATIC_RUNS_DIR)}, tmp / "server.log")
    server.start()
    shots = args.shots
    shots.mkdir(parents=True, exist_ok=True)
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=shutil.which("chromium"), args=CHROMIUM_ARGS,
                                                 headless=True)
            passes = [one_pass(browser, server.url, shots if i == 0 else None) for i in range(args.repeats)]
            browser.close()
    finally:
        server.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"dashboard redraw timings, median of {args.repeats} page loads (s); Chromium 1280x720; "
          f"{os.cpu_count()} cores")
    print(f"{'step':32s}{'median':>9s}{'min':>8s}{'max':>8s}")
    for step in passes[0]:
        values = [p[step] for p in passes]
        print(f"{step:32s}{statistics.median(values):9.2f}{min(values):8.2f}{max(values):8.2f}")
    print("load:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
