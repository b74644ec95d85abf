from __future__ import annotations

from collections import Counter

import numpy as np

from core.io.geography import ccg_outlines, load_geography
from core.io.reference import las_stations, type1_hospitals
from core.records.geography import CCG_SECTOR, SECTORS


def test_32_ccgs_in_five_sectors() -> None:
    geo = load_geography()
    assert len(geo.ccg_codes) == 32 and "city-and-hackney" in geo.ccg_codes
    assert "hackney" not in geo.ccg_codes and "city-of-london" not in geo.ccg_codes
    assert Counter(CCG_SECTOR[c] for c in geo.ccg_codes) == {"NW": 8, "NC": 5, "NE": 7, "SE": 6, "SW": 6}
    assert set(CCG_SECTOR.values()) == set(SECTORS)
    outlines = ccg_outlines()
    assert {f["properties"]["ccg"] for f in outlines["features"]} == set(geo.ccg_codes)


def test_point_in_ccg() -> None:
    geo = load_geography()
    places = {
        (51.5904, -0.1097): "haringey",  # Hornsey
        (51.5155, -0.0922): "city-and-hackney",  # Bank, City of London
        (51.5450, -0.0553): "city-and-hackney",  # Hackney Central
        (51.5007, -0.1246): "westminster",  # Westminster Bridge, north end
        (51.3762, -0.0982): "croydon",
        (51.5768, 0.1801): "havering",  # Romford
    }
    got = geo.ccg_of([p[0] for p in places], [p[1] for p in places])
    assert got == list(places.values())
    assert geo.ccg_of([52.2053, 51.30], [0.1218, -0.75]) == [None, None]  # Cambridge, Surrey


def test_boundary_tolerance_keeps_grid_points_just_outside() -> None:
    """A point 200 m beyond the boundary (a 100 m grid vertex, say) still belongs to the nearest CCG; 2 km does not."""
    geo = load_geography()
    lat, lon = 51.6917, -0.1  # near the northern tip of Enfield/Barnet
    rows = [geo.ccg_index(lat + d / 111_000, lon)[0] for d in np.arange(-500, 3000, 50)]
    inside = np.array(rows) >= 0
    edge = int(np.argmin(inside))  # first step outside the tolerance band
    assert inside[:edge].all() and not inside[edge:].any()


def test_reference_tables_are_inside_and_consistent() -> None:
    geo = load_geography()
    stations = las_stations(geo)
    assert len(stations) == 58 and stations["station_id"].is_unique
    assert (geo.ccg_index(stations["lat"], stations["lon"]) >= 0).all()
    hospitals = type1_hospitals()
    assert len(hospitals) == 27 and hospitals["hospital_id"].is_unique
    # the curated sector of every hospital is the sector of the CCG it lies in
    ccgs = geo.ccg_of(hospitals["lat"], hospitals["lon"])
    assert [CCG_SECTOR[c] for c in ccgs] == hospitals["sector"].tolist()
