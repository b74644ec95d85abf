"""The routing engine as the edge opens it: a network, and profiles read by name or path.

:class:`core.routing.engine.RoutingEngine` reads no files; this hands it :func:`core.io.profiles.read_profile`,
so that ``engine.router("blue-light")`` and ``engine.router("my-profile.json")`` work as every caller expects.
"""

from __future__ import annotations

from core.io.network import load_london
from core.io.profiles import read_profile
from core.routing.engine import RoutingEngine
from core.routing.network import RoadNetwork

__all__ = ["open_engine"]


def open_engine(net: RoadNetwork | None = None, *, max_snap_m: float = 1500.0) -> RoutingEngine:
    """The routing engine of ``net`` (None: the bundled London network), whose routers take profile names.

    >>> engine = open_engine()
    >>> engine.router("civilian").profile.name
    'civilian'
    """
    return RoutingEngine(
        net if net is not None else load_london(), max_snap_m=max_snap_m, read_profile=read_profile
    )
