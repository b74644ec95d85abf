"""One exception tree for Bluelight.

Every error the domain raises derives from :class:`BluelightError`, and each subclass also derives from the
matching built-in, so callers may catch either (``except ValueError`` still works). Messages say where and what:
the file, the row and the field when the input came from a file.
"""

from __future__ import annotations

__all__ = [
    "BluelightError",
    "CalibrationError",
    "ConfigError",
    "DataError",
    "NoRouteError",
    "OutsideNetworkError",
    "SimulationError",
    "UnknownIncidentError",
]


class BluelightError(Exception):
    """Root of every error Bluelight raises on purpose."""


class DataError(BluelightError, ValueError):
    """Input data is malformed or inconsistent (a file, a row, a field)."""


class ConfigError(BluelightError, ValueError):
    """A settings value or a profile file is invalid."""


class CalibrationError(BluelightError, RuntimeError):
    """A fit to observed data cannot be made: too few observations for its parameters, or no convergence."""


class SimulationError(BluelightError, RuntimeError):
    """A dispatch policy broke the simulation's rules (it chose a vehicle that is not idle): a bug to report."""


class NoRouteError(BluelightError, LookupError):
    """No path joins two points on the road network."""


class UnknownIncidentError(BluelightError, KeyError):
    """An incident id that is not in the data set (``args[0]`` is the id), as a KeyError would say."""


class OutsideNetworkError(DataError):
    """A point lies too far from any road to be snapped to the network.

    ``index`` is the position of the first offending point in the array the caller passed, so an entry point
    can translate it back into a file row.
    """

    def __init__(self, msg: str, *, index: int, distance_m: float) -> None:
        super().__init__(msg)
        self.index = index
        self.distance_m = distance_m
