"""London's clock: the time zone every local hour is taken in, and the hour of the week.

Rush hours, shifts and the study's bands follow local clocks (GMT in winter, BST in summer), so every
hour-of-week in Bluelight is London's, whichever layer asks for it.
"""

from __future__ import annotations

from datetime import datetime
from zoneinfo import ZoneInfo

import numpy as np
import numpy.typing as npt
import pandas as pd

from core.errors import ConfigError

__all__ = ["HOURS_PER_WEEK", "LONDON_TZ", "hour_of_week", "hours_of_week"]

HOURS_PER_WEEK = 168
"""Bins of an hour-of-week profile."""

LONDON_TZ = ZoneInfo("Europe/London")
"""Rush hours follow local clocks, so hour-of-week is taken in London time (GMT or BST)."""


def hour_of_week(when: datetime | int) -> int:
    """The hour-of-week bin (0 = Monday 00:00-00:59 London time) of a departure time.

    A naive datetime is taken as London local time; an aware one is converted; an int is taken as a bin.

    >>> hour_of_week(datetime(2016, 1, 4, 8, 30))  # a Monday
    8
    >>> from datetime import timezone
    >>> hour_of_week(datetime(2016, 7, 4, 7, 30, tzinfo=timezone.utc))  # 08:30 BST
    8
    """
    if isinstance(when, int | np.integer):
        if not 0 <= when < HOURS_PER_WEEK:
            msg = f"hour of week {when} is outside 0-{HOURS_PER_WEEK - 1}"
            raise ConfigError(msg)
        return int(when)
    local = when.replace(tzinfo=LONDON_TZ) if when.tzinfo is None else when.astimezone(LONDON_TZ)
    return local.weekday() * 24 + local.hour


def hours_of_week(
    times: pd.Series | pd.DatetimeIndex | pd.api.extensions.ExtensionArray,
) -> npt.NDArray[np.int64]:
    """:func:`hour_of_week` of many times at once (anything ``pd.DatetimeIndex`` takes; naive = London time).

    >>> hours_of_week(pd.to_datetime(["2016-01-04 08:30", "2016-01-05 00:10"])).tolist()  # a Monday, a Tuesday
    [8, 24]
    >>> hours_of_week(pd.to_datetime(["2016-07-04 07:30"]).tz_localize("UTC")).tolist()  # 08:30 BST
    [8]
    """
    index = pd.DatetimeIndex(times)
    local = index.tz_convert(LONDON_TZ) if index.tz is not None else index
    return np.asarray(local.day_of_week * 24 + local.hour, dtype=np.int64)
