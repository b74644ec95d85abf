"""The NumPy array aliases the type hints use: one row per vehicle, call or arc, with the dtype in the name.

One place for them (RQ's ``types.py`` idea), so that a hint reads the same in every module.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["BoolArray", "FloatArray", "IntArray"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
