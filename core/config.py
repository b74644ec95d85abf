"""Reading Bluelight's JSON configuration files with one kind of message: the file, then the field.

A calibration or model file is read by a ``build`` function that indexes the parsed JSON as usual
(``doc["fleet"]["aeu_units"]``); :func:`read_config` hands it the document wrapped so that every field read is
remembered, and turns whatever goes wrong into one :class:`~core.errors.ConfigError` that names the file and the
dotted field: ``london_2016.json, field 'fleet.aeu_units': missing`` rather than ``KeyError: 'aeu_units'``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from core.errors import ConfigError

__all__ = ["read_config"]

T = TypeVar("T")


class _MissingField(ConfigError, KeyError):
    """A field ``build`` asked for is not in the file (a KeyError too, as ``doc["x"]`` promises)."""


class _Fields(dict[str, Any]):
    """A JSON object that remembers the dotted name of the last field read from it (or from objects inside it)."""

    def __init__(self, doc: dict[str, Any], prefix: str, last: list[str]) -> None:
        super().__init__(doc)
        self._prefix, self._last = prefix, last

    def __getitem__(self, key: str) -> Any:
        name = f"{self._prefix}{key}"
        self._last[0] = name
        if not super().__contains__(key):
            raise _MissingField(name)
        return _wrap(super().__getitem__(key), name, self._last)

    def get(self, key: str, default: Any = None) -> Any:
        return self[key] if key in self else default  # noqa: SIM401  (self.get is this method)


def _wrap(value: Any, name: str, last: list[str]) -> Any:
    if isinstance(value, dict):
        return _Fields(value, name + ".", last)
    if isinstance(value, list):
        return [_wrap(v, f"{name}[{k}]", last) for k, v in enumerate(value)]
    return value


def read_config(path: Path, what: str, build: Callable[[dict[str, Any]], T]) -> T:
    """``build(doc)`` on the JSON object in ``path``; every failure a ConfigError naming ``path`` and the field.

    Raises
    ------
    ConfigError
        For a file that cannot be read, is not a JSON object, or lacks or mistypes a field ``build`` reads (and
        whatever ConfigError ``build`` raises itself).
    """
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        msg = f"{path}: not a valid {what} ({type(err).__name__}: {err})"
        raise ConfigError(msg) from err
    if not isinstance(doc, dict):
        msg = f"{path}: a {what} is a JSON object, not {type(doc).__name__}"
        raise ConfigError(msg)
    last = [""]
    try:
        return build(_Fields(doc, "", last))
    except _MissingField as err:
        msg = f"{path.name}, field {err.args[0]!r}: missing (a {what})"
        raise ConfigError(msg) from err
    except ConfigError:
        raise
    except KeyError as err:  # a plain dict inside (a section read through .items()): the key is all we know
        msg = f"{path.name}, field {err.args[0]!r}: missing (a {what})"
        raise ConfigError(msg) from err
    except (TypeError, ValueError, AttributeError) as err:
        msg = f"{path.name}, field {last[0]!r}: malformed ({err})"
        raise ConfigError(msg) from err
