"""Browser helpers shared by the e2e tests and bench/dashboard.py: Chromium flags, the shipped runs they
open, the JavaScript probes of the Bokeh document and the page actions (every wait bounded, none a sleep)."""

import re

from app.precompute import ANALYTIC_NAME, STUDY_NAME

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
# Shipped runs the tests open: truncations of the shipped study (run id '<study>-<label>').
JUPITER_RUN = f"{STUDY_NAME}-jupiter"
FICTITIOUS_RUN = f"{STUDY_NAME}-extra-1"
ANALYTIC_RUN = ANALYTIC_NAME
# Bounded waits (ms) for the browser: first page load (Bokeh, Panel, the first track) and each later redraw.
LOAD_TIMEOUT_MS = 60_000
REDRAW_TIMEOUT_MS = 30_000


def plot_data_js() -> str:
    """JS function: a summary string of every ColumnDataSource (changes whenever a plot's data change)."""
    return """() => {
  const parts = [];
  const brief = (v) =>
    (v != null && typeof v !== "string" && v.length !== undefined)
      ? `[${v.length}:${v[0]}:${v[v.length - 1]}]` : String(v);
  for (const doc of Bokeh.documents) for (const model of doc.all_models) {
    if (!model.data || model.type !== "ColumnDataSource") continue;
    for (const [key, column] of Object.entries(model.data))
      if (column && column.length)
        parts.push(`${model.id}:${key}:${column.length}:${brief(column[0])}:${brief(column[column.length - 1])}`);
  }
  return parts.sort().join("|");
}"""


def figure_title_js() -> str:
    """JS function (prefix) -> whether a Figure's title starts with prefix (titles not yet set are skipped)."""
    return """(prefix) => Bokeh.documents.some((doc) => [...doc.all_models].some((m) => {
  try { return m.type === "Figure" && m.title && (m.title.text || "").startsWith(prefix); }
  catch (error) { return false; }
}))"""


TRACK_READY = ".gaiarel-track-plot canvas"


def open_dashboard(page, url, query="", ready=TRACK_READY):
    """Load the dashboard (with a URL query, e.g. '?tab=results&run=<id>') and wait for the `ready` element
    (by default the Track plot, then also its first track)."""
    page.goto(url + "/" + query)
    page.locator(ready).first.wait_for(state="visible", timeout=LOAD_TIMEOUT_MS)
    if ready == TRACK_READY:
        page.locator(".gaiarel-track-summary", has_text="samples").wait_for(timeout=LOAD_TIMEOUT_MS)


def open_tab(page, name):
    page.locator(".bk-tab", has_text=re.compile(f"^{re.escape(name)}$")).click()


def select_option(page, selector, text):
    """Choose the option of a Select whose label contains `text` (run selectors show 'name · id')."""
    select = page.locator(selector).first
    option = select.locator("option", has_text=text).first
    option.wait_for(state="attached", timeout=REDRAW_TIMEOUT_MS)  # the run list may still be on its way
    label = option.inner_text()
    select.select_option(label=label)
    return label


# Probes of what the browser shows (tests/e2e/test_dashboard_values.py, bench/dashboard.py). Panel renders
# its panes in shadow roots, so each probe walks them.
_SHADOW_ROOTS_JS = """const roots = [document];
  const walk = (root) => {
    for (const el of root.querySelectorAll('*')) if (el.shadowRoot) { roots.push(el.shadowRoot); walk(el.shadowRoot); }
  };
  walk(document);"""
# The rendered rows (cell texts, top to bottom) of the DataTable whose header holds `header`, with its headers;
# null when there is none. SlickGrid draws only the rows in view.
TABLE_JS = f"""(header) => {{
  {_SHADOW_ROOTS_JS}
  for (const root of roots) for (const head of root.querySelectorAll('.slick-header-columns')) {{
    const heads = [...head.querySelectorAll('.slick-column-name')].map((e) => e.textContent.trim());
    if (!heads.includes(header)) continue;
    const grid = head.closest('.slick-container') || root;
    const rows = [...grid.querySelectorAll('.slick-row')]
      .sort((a, b) => parseFloat(a.style.top) - parseFloat(b.style.top));
    return {{heads, rows: rows.map((r) => [...r.querySelectorAll('.slick-cell')].map((c) => c.textContent.trim())),
            links: rows.map((r) => [...r.querySelectorAll('a')].map((a) => a.getAttribute('href')))}};
  }}
  return null;
}}"""
# The visible text of the element(s) of CSS class `name` (a Markdown pane), shadow roots included.
TEXT_JS = f"""(name) => {{
  {_SHADOW_ROOTS_JS}
  const texts = [];
  const text = (el) => (el.shadowRoot ? text(el.shadowRoot) : "") + [...el.childNodes].map((c) =>
    c.nodeType === 3 ? c.textContent : (c.nodeType === 1 && c.tagName !== 'STYLE' ? text(c) : "")).join("");
  for (const root of roots) for (const el of root.querySelectorAll('.' + name)) texts.push(text(el));
  return texts.join(" ").replace(/\\s+/g, " ").trim();
}}"""
# Every visible Figure's title.
TITLES_JS = """() => {
  const out = [];
  const visit = (view) => {
    if (!view) return;
    if (view.model.type === "Figure" && view.el.offsetParent !== null)
      out.push((view.model.title && view.model.title.text) || "");
    for (const child of (view.child_views || [])) visit(child);
  };
  for (const root of Object.values(Bokeh.index)) visit(root);
  return out;
}"""
# The data (plain arrays; an image column flattened) of every ColumnDataSource drawn by a visible Figure whose title
# starts with `prefix`.
FIGURE_DATA_JS = """(prefix) => {
  const out = [];
  const plain = (v) => (v && v.length !== undefined && typeof v !== "string") ? [...v].map((x) =>
    (x && x.length !== undefined && typeof x !== "string") ? [...x] : x) : v;
  const visit = (view) => {
    if (!view) return;
    const m = view.model;
    if (m.type === "Figure" && view.el.offsetParent !== null && ((m.title && m.title.text) || "").startsWith(prefix))
      for (const r of m.renderers) if (r.data_source && r.data_source.data)
        out.push(Object.fromEntries(Object.entries(r.data_source.data).map(([k, v]) => [k, plain(v)])));
    for (const child of (view.child_views || [])) visit(child);
  };
  for (const root of Object.values(Bokeh.index)) visit(root);
  return out;
}"""
