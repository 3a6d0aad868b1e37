"""Array checks shared by the physics modules that broadcast over samples (SFD, oil).

Every public function of those modules takes scalars or NumPy arrays (one element per sample)
and gives a ``float`` back for scalar input; these helpers name the field and the first bad
value in their messages.
"""
from __future__ import annotations

from typing import Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FloatOrArray", "as_array", "out", "require", "require_ordered", "stored"]

FloatOrArray = Union[float, NDArray[np.float64]]


def as_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Convert to a float array and require every element to be finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}") from exc
    require(name, arr, np.isfinite(arr), "finite")
    return arr


def require(name: str, arr: NDArray[np.float64], ok: ArrayLike, requirement: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the first offending value unless all ``ok``."""
    ok = np.asarray(ok, dtype=bool)
    if ok.all():
        return
    values = np.broadcast_to(arr, np.broadcast_shapes(arr.shape, ok.shape))
    bad_index = tuple(int(i) for i in np.argwhere(~np.broadcast_to(ok, values.shape))[0])
    bad = values[bad_index] if bad_index else values[()]
    where = f" (at index {bad_index if len(bad_index) > 1 else bad_index[0]})" if bad_index else ""
    raise ValueError(f"{name} must be {requirement}, got {float(bad)!r}{where}")


def require_ordered(
    name_low: str, low: NDArray[np.float64], name_high: str, high: NDArray[np.float64],
    strict: bool,
) -> None:
    """Raise ``ValueError`` naming both fields unless ``high > low`` (or ``>=``) everywhere."""
    low_b, high_b = np.broadcast_arrays(low, high)
    ok = high_b > low_b if strict else high_b >= low_b
    if ok.all():
        return
    idx = tuple(int(i) for i in np.argwhere(~ok)[0])
    where = f" (at index {idx if len(idx) > 1 else idx[0]})" if idx else ""
    raise ValueError(
        f"{name_high} must be {'>' if strict else '>='} {name_low}, got {name_high}="
        f"{float(high_b[idx])!r} and {name_low}={float(low_b[idx])!r}{where}")


def out(arr: NDArray[np.float64]) -> FloatOrArray:
    """Return a Python float for 0-d results, the array otherwise."""
    arr = np.asarray(arr, dtype=float)
    return float(arr) if arr.ndim == 0 else arr


def stored(arr: NDArray[np.float64]) -> FloatOrArray:
    """Value kept in a frozen dataclass: a float, or a read-only copy of the array."""
    if arr.ndim == 0:
        return float(arr)
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


