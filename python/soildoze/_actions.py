"""Checking actions before they reach the core: one rule for the single and vector envs."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from soildoze._core import InvalidAction


def real_actions(action: Any, shape: tuple[int, ...], name: str = "action") -> NDArray[np.float64]:
    """``action`` as float64 of ``shape``, or ``InvalidAction`` naming what arrived.

    Booleans, integers and floats of any width are taken; complex numbers, strings, dates
    and objects are refused rather than coerced, as are NaN and infinities.
    """
    raw = np.asarray(action)
    if raw.dtype.kind not in "biuf":
        raise InvalidAction(f"{name}: expected real numbers, got an array of {raw.dtype}")
    a = raw.astype(np.float64)
    if a.shape != shape:
        raise InvalidAction(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidAction(f"{name}: expected finite values, got NaN or infinity")
    return a
