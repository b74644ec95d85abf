"""London's 2016 CCGs and LAS sectors, and which CCG a point lies in.

In 2016 London's 32 clinical commissioning groups (CCGs) were coterminous with the boroughs, except that the
City of London and Hackney formed one ("NHS City and Hackney"). LAS grouped them into five sectors; Bluelight
takes the sectors to be the 2016 STP footprints (North West 8 CCGs, North Central 5, North East 7, South East 6,
South West 6), which is also how the curated hospital list assigns its sectors.

Representation: a raster of CCG indices on a 50 m British National Grid (cells whose centre lies in a CCG; cells
outside London but within :data:`BOUNDARY_TOLERANCE_M` of it take the nearest CCG, so points quantised to the
100 m grid at the boundary still count as inside). Built by ``scripts/build_geography.py``; a lookup is an array
index, fast enough for a year of incidents at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from core.coords import on_distinct_points, to_bng

__all__ = ["BOUNDARY_TOLERANCE_M", "CCG_SECTOR", "SECTORS", "Geography", "area_ccgs"]

SECTORS: dict[str, str] = {
    "NW": "North West",
    "NC": "North Central",
    "NE": "North East",
    "SE": "South East",
    "SW": "South West",
}
"""The five LAS sectors by code."""

CCG_SECTOR: dict[str, str] = {
    # North West London
    "brent": "NW",
    "ealing": "NW",
    "hammersmith-and-fulham": "NW",
    "harrow": "NW",
    "hillingdon": "NW",
    "hounslow": "NW",
    "kensington-and-chelsea": "NW",
    "westminster": "NW",
    # North Central London
    "barnet": "NC",
    "camden": "NC",
    "enfield": "NC",
    "haringey": "NC",
    "islington": "NC",
    # North East London
    "barking-and-dagenham": "NE",
    "city-and-hackney": "NE",
    "havering": "NE",
    "newham": "NE",
    "redbridge": "NE",
    "tower-hamlets": "NE",
    "waltham-forest": "NE",
    # South East London
    "bexley": "SE",
    "bromley": "SE",
    "greenwich": "SE",
    "lambeth": "SE",
    "lewisham": "SE",
    "southwark": "SE",
    # South West London
    "croydon": "SW",
    "kingston-upon-thames": "SW",
    "merton": "SW",
    "richmond-upon-thames": "SW",
    "sutton": "SW",
    "wandsworth": "SW",
}
"""Each CCG's sector. CCG codes are slugs of the borough names ("city-and-hackney" for the merged one)."""

BOUNDARY_TOLERANCE_M = 500.0
"""Points outside every CCG polygon but this close to one belong to the nearest CCG."""


def area_ccgs(area: str | None) -> list[str] | None:
    """An area as pages name it: a CCG slug, or ``sector:NE`` for every CCG of a sector; None: all London."""
    if not area:
        return None
    if area.startswith("sector:"):
        return sorted(c for c, sector in CCG_SECTOR.items() if sector == area.removeprefix("sector:"))
    return [area]


@dataclass(frozen=True, eq=False)
class Geography:
    """The CCG table and raster (module docstring). ``ccg_codes[i]`` is the CCG of raster value ``i``."""

    ccg_codes: tuple[str, ...]
    ccg_names: tuple[str, ...]
    raster: npt.NDArray[np.int8]
    """Shape ``(rows, cols)``; row 0 is the southern edge; -1 means outside London."""
    origin_m: tuple[float, float]
    """BNG easting and northing of the south-west corner of cell ``(0, 0)``."""
    cell_m: float

    def ccg_index(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Index into ``ccg_codes`` of each point's CCG, -1 where it is outside London (internal form).

        Each distinct point is projected once (:func:`core.coords.on_distinct_points`): projecting is the slow part.
        """
        (index,) = on_distinct_points(lambda la, lo: (self.ccg_index_bng(*to_bng(la, lo)),), lat, lon)
        return index

    def ccg_index_bng(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """As :meth:`ccg_index`, for British National Grid easting/northing in metres."""
        col = np.floor((np.asarray(x_m, dtype=float) - self.origin_m[0]) / self.cell_m)
        row = np.floor((np.asarray(y_m, dtype=float) - self.origin_m[1]) / self.cell_m)
        rows, cols = self.raster.shape
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        out = np.full(np.shape(col), -1, dtype=np.int64)
        out[inside] = self.raster[row[inside].astype(np.int64), col[inside].astype(np.int64)]
        return out

    def name_of(self, code: str | None) -> str:
        """A CCG's name as London writes it ("City and Hackney", "Kingston upon Thames").

        None (a place outside them) reads "outside London's CCGs"; an unknown code stays as it is.
        """
        if code is None:
            return "outside London's CCGs"
        return self.ccg_names[self.ccg_codes.index(code)] if code in self.ccg_codes else code

    def ccg_of(self, lat: npt.ArrayLike, lon: npt.ArrayLike) -> list[str | None]:
        """The CCG code of each point, None outside London."""
        return [self.ccg_codes[i] if i >= 0 else None for i in self.ccg_index(lat, lon).tolist()]
