"""GET /api/runs/{id}/errors filters (pixel, cone, source id) and downloads (CSV, FITS, VOTable), and
GET /api/runs/{id}/sources/{source_id}, in process against a real run and the shipped runs."""

import io

import healpy as hp
import numpy as np
import pytest
from astropy import units as u
from astropy.coordinates import SkyCoord
from astropy.table import Table

from core.physics.time import iso_to_jd, jd_to_julian_epoch
from core.vocabulary import PARAMETERS
from tests.app.results_fixtures import shipped, small  # noqa: F401

ERRORS = "/api/runs/small-uniform/errors"


def _columns(client, url=ERRORS, **params):
    response = client.get(url, params={"limit": 100_000} | params)
    assert response.status_code == 200, response.text
    return response.json()["columns"]


def _as_float(values):
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def test_rows_list_the_proper_motions_after_the_parallax(small):
    names = list(_columns(small, limit=1))
    assert names[:7] == ["source_id", "ra_deg", "dec_deg", "parallax_mas", "pmra_mas_yr", "pmdec_mas_yr", "n_obs"]
    assert names[7:] == [f"d_{name}" for name in PARAMETERS]


def test_a_pixels_rows_are_the_sources_in_that_pixel(small):
    everything = _columns(small)
    nside = 4
    pixels = hp.ang2pix(nside, everything["ra_deg"], everything["dec_deg"], lonlat=True)
    pixel = int(np.bincount(pixels).argmax())
    rows = _columns(small, nside=nside, pixel=pixel)
    assert np.all(hp.ang2pix(nside, rows["ra_deg"], rows["dec_deg"], lonlat=True) == pixel)
    assert sorted(rows["source_id"]) == sorted(np.asarray(everything["source_id"])[pixels == pixel].tolist())


def test_a_cones_rows_are_the_sources_within_its_radius(small):
    everything = _columns(small)
    centre = SkyCoord(120.0, -30.0, unit="deg")
    separation = centre.separation(SkyCoord(everything["ra_deg"], everything["dec_deg"], unit="deg")).deg
    rows = _columns(small, ra_deg=120.0, dec_deg=-30.0, radius_deg=10.0)
    assert sorted(rows["source_id"]) == sorted(np.asarray(everything["source_id"])[separation <= 10.0].tolist())
    assert len(rows["source_id"]) > 5


def test_a_source_id_selects_its_row(small):
    rows = _columns(small, source_id=17)
    assert rows["source_id"] == [17] and len(rows["d_dec_uas"]) == 1


@pytest.mark.parametrize("params, field", [
    ({"nside": 4}, "pixel"), ({"pixel": 3}, "nside"), ({"nside": 3, "pixel": 1}, "nside"),
    ({"nside": 1, "pixel": 12}, "pixel"), ({"ra_deg": 10.0, "dec_deg": 5.0}, "radius_deg"),
    ({"radius_deg": 1.0}, "ra_deg"), ({"format": "xml"}, "format"), ({"colour": "red"}, "colour"),
])
def test_incomplete_or_invalid_filters_are_refused_at_the_field(small, params, field):
    response = small.get(ERRORS, params=params)
    assert response.status_code == 422, response.text
    assert field in [loc[-1] for loc in (error["loc"] for error in response.json()["errors"])]


@pytest.mark.parametrize("file_format, media_type, suffix, astropy_format", [
    ("csv", "text/csv", "csv", "ascii.csv"), ("fits", "application/fits", "fits", "fits"),
    ("votable", "application/x-votable+xml", "vot", "votable"),
])
def test_downloads_read_back_equal_the_json_rows(small, file_format, media_type, suffix, astropy_format):
    params = {"nside": 2, "pixel": 5}
    rows = _columns(small, **params)
    response = small.get(ERRORS, params=params | {"format": file_format})
    assert response.status_code == 200
    assert response.headers["content-type"].startswith(media_type)
    assert response.headers["content-disposition"] == f'attachment; filename="small-uniform-errors.{suffix}"'
    table = Table.read(io.BytesIO(response.content), format=astropy_format)
    assert table.colnames == list(rows)
    for name, values in rows.items():
        np.testing.assert_array_equal(np.asarray(table[name], dtype=float), _as_float(values), err_msg=name)
    if file_format != "csv":
        assert table["d_pmra_uas_yr"].unit.to(u.uas / u.yr) == pytest.approx(1.0) and table["ra_deg"].unit == u.deg


def test_the_whole_table_downloads_as_fits(small, pipeline_run):
    response = small.get(ERRORS, params={"format": "fits"})
    table = Table.read(io.BytesIO(response.content))
    original = Table.read(pipeline_run / "small-uniform" / "errors.fits")
    assert len(table) == len(original) == 2000
    for name in original.colnames:
        np.testing.assert_array_equal(table[name], original[name])


def test_downloads_are_paged_and_capped(small, pipeline_run):
    """A download holds rows offset..offset+limit of the selection (X-Total-Count: all of them), at most
    MAX_DOWNLOAD_ROWS per request (422 at limit beyond)."""
    from app.services.results import MAX_DOWNLOAD_ROWS

    original = Table.read(pipeline_run / "small-uniform" / "errors.fits")
    pages = [small.get(ERRORS, params={"format": "csv", "offset": offset, "limit": 700}) for offset in (0, 700, 1400)]
    assert [page.headers["x-total-count"] for page in pages] == ["2000"] * 3
    tables = [Table.read(io.BytesIO(page.content), format="ascii.csv") for page in pages]
    assert [len(table) for table in tables] == [700, 700, 600]
    np.testing.assert_array_equal(np.concatenate([t["source_id"] for t in tables]), original["source_id"])
    response = small.get(ERRORS, params={"format": "votable", "limit": MAX_DOWNLOAD_ROWS + 1})
    assert response.status_code == 422 and response.json()["errors"][0]["loc"] == ["query", "limit"]


def test_a_source_has_its_row_and_the_runs_period(small):
    stats = small.get("/api/runs/small-uniform/stats").json()
    row = {name: values[0] for name, values in _columns(small, source_id=42).items()}
    doc = small.get("/api/runs/small-uniform/sources/42").json()
    for name in ("source_id", "ra_deg", "dec_deg", "parallax_mas", "pmra_mas_yr", "pmdec_mas_yr", "n_obs"):
        assert doc[name] == row[name]
    assert doc["errors"] == {name: row[f"d_{name}"] for name in PARAMETERS}
    start, end = (float(jd_to_julian_epoch(iso_to_jd(stats["config"][key]))) for key in ("start", "end"))
    assert (doc["start_jyear"], doc["end_jyear"]) == pytest.approx((start, end))
    assert doc["epoch_jyear"] == pytest.approx(0.5 * (start + end))


def test_a_source_outside_the_table_is_not_found(small):
    response = small.get("/api/runs/small-uniform/sources/5000")
    assert response.status_code == 404 and "5000" in response.json()["detail"]


def test_shipped_rows_get_the_proper_motions_of_the_regenerated_catalogue(shipped):
    rows = _columns(shipped, "/api/runs/truncations-saturn/errors", limit=50)
    assert rows["pmra_mas_yr"] == [0.0] * 50 == rows["pmdec_mas_yr"]  # the uniform catalogue has none
    doc = shipped.get(f"/api/runs/truncations-saturn/sources/{rows['source_id'][3]}").json()
    assert doc["ra_deg"] == rows["ra_deg"][3] and doc["errors"]["dec_uas"] == rows["d_dec_uas"][3]
    assert (doc["start_jyear"], doc["end_jyear"]) == pytest.approx((2014.0, 2019.0), abs=1e-2)
