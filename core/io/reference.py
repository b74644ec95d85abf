"""The bundled reference tables: ambulance stations and type-1 emergency departments, in data-set form.

Stations: OpenStreetMap ``emergency=ambulance_station`` features in Greater London (export of 2026-06-06, ODbL).
Of its 89 rows :func:`las_stations` keeps the 54 named LAS stations, the one unnamed feature operated by LAS, and
adds the unnamed features of unknown operator that lie in London (4 of 5: Sutton, Redbridge, Shoreditch and
Mill Hill, all LAS station sites): 58 stations. It drops 3 duplicates, HART (2),
control rooms (2), logistics, an annexe, a cycle base and 19 features of other operators (St John Ambulance,
neighbouring trusts, hospital bays), and whatever lies outside Greater London (Epsom). OSM is incomplete: LAS runs
about 70 stations, so some areas (Romford, for one) are served from farther away than in reality.

Hospitals: the 27 London type-1 (24/7 major) emergency departments curated from the NHS Choices list of
2018-01-30 (OGL v3), with their LAS sector.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from core.bundled import bundled_path
from core.records.geography import Geography

__all__ = ["LAS_STATION_ROLES", "las_stations", "type1_hospitals"]

LAS_STATION_ROLES = frozenset({"las_station", "las_station_unnamed", "unnamed"})
"""Rows of the OSM export taken as operational LAS ambulance stations."""


def _data(name: str) -> Path:
    return bundled_path(name)


def _station_id(name: str, osm_id: str) -> str:
    base = re.sub(r"\(.*?\)|ambulance station|london ambulance service", "", name, flags=re.IGNORECASE)
    slug = re.sub(r"[^a-z0-9]+", "-", base.lower()).strip("-")
    return slug or f"osm-{osm_id}"


def las_stations(geo: Geography) -> pd.DataFrame:
    """LAS stations inside London as a ``stations`` table (``station_id, name, lat, lon, ccg``)."""
    raw = pd.read_csv(
        _data("las_ambulance_stations_osm_2026-06-06.csv"), dtype={"osm_id": str}, keep_default_na=False
    )
    raw = raw[raw["role"].isin(LAS_STATION_ROLES)]
    idx = geo.ccg_index(raw["lat"].to_numpy(float), raw["lon"].to_numpy(float))
    raw = raw[idx >= 0].assign(ccg=[geo.ccg_codes[i] for i in idx[idx >= 0]])
    names = [n or f"LAS station (OSM {o})" for n, o in zip(raw["name"], raw["osm_id"], strict=True)]
    out = pd.DataFrame(
        {
            "station_id": [_station_id(n, o) for n, o in zip(raw["name"], raw["osm_id"], strict=True)],
            "name": names,
            "lat": np.round(raw["lat"].to_numpy(float), 6),
            "lon": np.round(raw["lon"].to_numpy(float), 6),
            "ccg": raw["ccg"].to_numpy(),
        }
    )
    assert out["station_id"].is_unique, out["station_id"][out["station_id"].duplicated()].tolist()
    return out.sort_values("station_id", ignore_index=True)


def type1_hospitals() -> pd.DataFrame:
    """The 27 type-1 emergency departments as a ``hospitals`` table (``hospital_id, name, lat, lon, sector``)."""
    raw = pd.read_csv(_data("london_type1_ae_sites_curated.csv"), keep_default_na=False)
    return pd.DataFrame(
        {
            "hospital_id": raw["ods_site_code"].astype(str),
            "name": raw["name"].astype(str),
            "lat": raw["lat"].to_numpy(np.float64),
            "lon": raw["lon"].to_numpy(np.float64),
            "sector": raw["london_sector"].astype(str),
        }
    )
