"""Travel-time profiles: how fast a vehicle drives each arc at each hour of the week.

A profile is data (one JSON file each, ``core/data/profiles/``; :func:`core.io.profiles.read_profile` reads them), so a
service can calibrate its own. Two kinds:

- :class:`NetworkProfile` (``blue-light``, ``civilian``): the speed on an arc is
  ``min(base[class] × factor[class, hour_of_week], limit × limit_factor)``, where ``base`` is either
  ``limit × speed_fraction_of_limit[class]`` or a fixed ``speed_kph[class]`` that ignores the limit (what a
  profile fitted to real blue-light journeys found better: 20 mph zones do not slow a fire engine much), and
  ``limit_factor`` may be absent (no cap). ``factor`` has 168 hourly bins per road class, Monday 00:00 first, in
  London local time. An optional ``junction_delay_s`` is added to every arc that ends at a junction (a node with
  three or more neighbours): the time lost slowing for it, so routes through many side streets cost more than
  their length alone says.
- :class:`StraightLineProfile` (``straight-line``): great-circle distance × detour factor at one fixed speed.

Hours whose factors are equal for every class share a *band*, and a router prepares one set of weights per band,
not per hour: the bundled civilian profile has 8 bands, not 168.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from core.clock import HOURS_PER_WEEK
from core.errors import ConfigError
from core.routing.network import RoadNetwork
from core.routing.spread import ResidualModel

_Metres = TypeVar("_Metres", float, npt.NDArray[np.float64])

__all__ = [
    "MIN_BAND_JOURNEYS",
    "PROFILE_NAMES",
    "TIME_BANDS",
    "NetworkProfile",
    "Profile",
    "StraightLineProfile",
    "time_band_of_hour",
]

PROFILE_NAMES: tuple[str, ...] = ("blue-light", "blue-light-literature", "civilian", "straight-line")
"""The profiles bundled with Bluelight (``blue-light`` is fitted to real LFB journeys; see its file)."""


TIME_BANDS: tuple[str, ...] = (
    "weekday_day",
    "night",
    "weekday_am_peak",
    "weekday_pm_peak",
    "evening",
    "weekend_day",
)
"""Time-of-day bands (London local time): weekday day = Mon-Fri 06:00-06:59 and 10:00-15:59 (the reference);
night = 00:00-05:59; weekday AM peak = Mon-Fri 07:00-09:59; weekday PM peak = Mon-Fri 16:00-18:59;
evening = 19:00-23:59; weekend day = Sat-Sun 06:00-18:59."""

MIN_BAND_JOURNEYS = 200
"""A band's own factor or delay is fitted only from at least this many journeys in it; otherwise the reference
band's applies."""


def time_band_of_hour() -> npt.NDArray[np.int64]:
    """The :data:`TIME_BANDS` index of each hour of the week (0 = Monday 00:00).

    >>> TIME_BANDS[time_band_of_hour()[8]]  # Monday 08:00
    'weekday_am_peak'
    """
    out = np.empty(HOURS_PER_WEEK, dtype=np.int64)
    for h in range(HOURS_PER_WEEK):
        day, hour = divmod(h, 24)
        weekday = day < 5
        if hour < 6:
            name = "night"
        elif hour >= 19:
            name = "evening"
        elif not weekday:
            name = "weekend_day"
        elif 7 <= hour < 10:
            name = "weekday_am_peak"
        elif 16 <= hour < 19:
            name = "weekday_pm_peak"
        else:
            name = "weekday_day"
        out[h] = TIME_BANDS.index(name)
    return out


@dataclass(frozen=True, eq=False, kw_only=True)
class NetworkProfile:
    """Speeds on the road network by road class and hour of week (module docstring for the formula).

    Exactly one of ``speed_fraction_of_limit`` and ``speed_kph`` is given.
    """

    name: str
    description: str
    hour_factor: npt.NDArray[np.float64]
    """Shape ``(n_classes, 168)``: congestion multiplier per class and hour of week."""
    offroad_speed_kph: float
    """Speed of the leg between a point and its snapped node (private drives, estates, car parks)."""
    speed_fraction_of_limit: npt.NDArray[np.float64] | None = None
    """Shape ``(n_classes,)``: the share of the speed limit driven at factor 1."""
    speed_kph: npt.NDArray[np.float64] | None = None
    """Shape ``(n_classes,)``: the speed driven at factor 1 whatever the limit."""
    limit_factor: float | None = None
    """Speeds never exceed ``limit × limit_factor`` (1.0: the law; above 1: blue-light exemption; None: no cap)."""
    junction_delay_s: float = 0.0
    """Seconds added to each arc that ends at a junction (three or more neighbouring nodes)."""
    sources: tuple[str, ...] = ()
    fitted_to: str | None = None
    """The fingerprint of the observed journeys the profile was fitted to, if it was (scoring it on them again is
    in-sample; :attr:`core.routing.journeys.ObservedJourneys.fingerprint`)."""
    spread: ResidualModel | None = None
    """How real journeys spread around this profile's prediction (:mod:`core.routing.spread`), if it was fitted to
    any: ``calibrate-profile`` fits it; without it the profile answers points only."""

    def __post_init__(self) -> None:
        if (self.speed_fraction_of_limit is None) == (self.speed_kph is None):
            msg = f"profile {self.name!r}: give exactly one of speed_fraction_of_limit and speed_kph"
            raise ConfigError(msg)

    @property
    def band_of_hour(self) -> npt.NDArray[np.int64]:
        """Band index of each hour of the week; hours with identical factors share a band."""
        _, inverse = np.unique(self.hour_factor.T, axis=0, return_inverse=True)
        return np.asarray(inverse, dtype=np.int64).reshape(HOURS_PER_WEEK)

    def arc_speed_kph(self, net: RoadNetwork, hour: int) -> npt.NDArray[np.float64]:
        """Speed on every arc of ``net`` in hour-of-week ``hour``."""
        limit = net.arc_maxspeed_kph
        cls = net.arc_class
        if self.speed_kph is not None:
            base = self.speed_kph[cls]
        else:
            assert self.speed_fraction_of_limit is not None  # __post_init__: exactly one is given
            base = limit * self.speed_fraction_of_limit[cls]
        speed = base * self.hour_factor[cls, hour]
        if self.limit_factor is not None:
            speed = np.minimum(speed, limit * self.limit_factor)
        return np.asarray(speed, dtype=np.float64)

    def arc_travel_time_s(self, net: RoadNetwork, hour: int) -> npt.NDArray[np.float64]:
        """Time to drive every arc of ``net`` in hour-of-week ``hour``, in seconds (junction delays included)."""
        seconds = net.arc_length_m / (self.arc_speed_kph(net, hour) / 3.6)
        if self.junction_delay_s:
            seconds = seconds + self.junction_delay_s * net.node_is_junction[net.arc_head]
        return np.asarray(seconds, dtype=np.float64)

    def offroad_time_s(self, snap_m: _Metres) -> _Metres:
        """Time for the off-road legs of length ``snap_m`` metres (an array, or one leg as a float)."""
        return snap_m / (self.offroad_speed_kph / 3.6)

    def top_speed_kph(self, net: RoadNetwork) -> float:
        """The fastest this profile moves anywhere on ``net`` at any hour, off-road legs included.

        A bound: no vehicle farther than this speed times a travel time, as the crow flies, can arrive within it.
        """
        bands = np.unique(self.band_of_hour, return_index=True)[1]
        on_road = max(float(self.arc_speed_kph(net, int(h)).max(initial=0.0)) for h in bands)
        return max(on_road, self.offroad_speed_kph)


@dataclass(frozen=True)
class StraightLineProfile:
    """Crow-flies distance × ``detour_factor`` at ``speed_kph``: no network, no time of day."""

    name: str
    description: str
    speed_kph: float
    detour_factor: float
    sources: tuple[str, ...] = ()
    spread: ResidualModel | None = None
    """As :attr:`NetworkProfile.spread`: how real journeys spread around its prediction, if fitted (so far never)."""

    def top_speed_kph(self, net: RoadNetwork | None = None) -> float:
        """The speed as the crow flies (the detour taken out): the bound of :meth:`NetworkProfile.top_speed_kph`."""
        return self.speed_kph / self.detour_factor


Profile = NetworkProfile | StraightLineProfile
"""Either kind of profile: what a router is built from."""
