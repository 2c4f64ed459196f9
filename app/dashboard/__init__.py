"""The Panel dashboard served by the job service at / (Track, Encounter, Runs, Results pages).

Stages as in LSST's schedview: `collect` (documents from the REST API, in process), `compute` (documents ->
plot-ready arrays), `plots` (HoloViews/Bokeh objects, testable without a server), `pages` (param.Parameterized
components) and `server` (mounting the pages in the FastAPI app).
"""
