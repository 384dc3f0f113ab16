"""Input validation: the one place where times and boundary data are checked.

Every public entry point calls these helpers, so every bad input meets the same
message: ``ValueError`` or ``TypeError`` naming the argument in backticks.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["as_array", "as_times", "as_joint_values", "as_positions", "JointData",
           "as_count", "as_positive", "as_margin"]


def as_array(value, name: str) -> np.ndarray:
    """Return ``value`` as a float array, raising ``TypeError`` for non-numeric input."""
    if value is None:
        raise TypeError(f"`{name}` must be numeric, not None.")
    try:
        arr = np.asarray(value)
    except OverflowError:  # integers beyond 64 bits
        arr = np.asarray(value, dtype=object)
    except (ValueError, TypeError) as exc:  # ragged nested sequences
        raise ValueError(f"`{name}` must be a rectangular array of numbers ({exc}).") from None
    if arr.dtype.kind not in "iuf":
        if arr.dtype.kind == "O":
            try:
                arr = arr.astype(float)
            except OverflowError:
                raise ValueError(f"`{name}` is too large for a float (above 1.8e308)."
                                 ) from None
            except (TypeError, ValueError):
                raise TypeError(f"`{name}` must be numeric, got {type(value).__name__}.") from None
        else:
            raise TypeError(f"`{name}` must be real numbers, got dtype {arr.dtype}.")
    arr = arr.astype(float, copy=False)
    return arr


def _require_finite(arr: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must contain only finite values.")


def as_times(times, name: str = "times") -> np.ndarray:
    """Validate a time grid: 1-D, at least two entries, finite, strictly increasing."""
    t = as_array(times, name)
    if t.ndim != 1:
        raise ValueError(f"`{name}` must be one-dimensional, got shape {t.shape}.")
    if t.size < 2:
        raise ValueError(f"`{name}` must have at least two entries, got {t.size}.")
    _require_finite(t, name)
    h = np.diff(t)
    if np.any(h <= 0.0):
        i = int(np.argmax(h <= 0.0))
        raise ValueError(
            f"`{name}` must be strictly increasing (entry {i + 1} = {float(t[i + 1])!r} "
            f"follows {float(t[i])!r})."
        )
    span = t[-1] - t[0]
    if not np.isfinite(span) or span > MAX_SPAN:
        raise ValueError(f"`{name}` spans {float(span):g} s, beyond the {MAX_SPAN:g} s the "
                         "spline's powers of time can hold.")
    if h.min() < MIN_STEP:
        raise ValueError(f"`{name}` has a step of {float(h.min()):g} s, below the {MIN_STEP:g} "
                         "s whose cubes a float still holds.")
    return t


#: the longest span and the shortest step of a time grid (the spline works with h^5
#: and 1/h^3: beyond these they overflow or lose every digit)
MAX_SPAN = 1e60
MIN_STEP = 1e-60
#: the largest magnitude of a boundary value (the jerk integral holds its square)
MAX_VALUE = 1e150


class JointData:
    """Boundary data normalised to a common number of joints.

    Attributes
    ----------
    values : dict of str -> ndarray of shape (n_dof,)
    n_dof : int
    scalar : bool
        True when every input was a scalar: results then have no joint axis.
    """

    __slots__ = ("values", "n_dof", "scalar")

    def __init__(self, values, n_dof, scalar):
        self.values = values
        self.n_dof = n_dof
        self.scalar = scalar


def _too_large(name, value):
    raise ValueError(f"`{name}` = {float(value):g} exceeds {MAX_VALUE:g} in magnitude: the "
                     "jerk integral (its square over a time to the fifth) would overflow.")


def as_joint_values(n_dof: int | None = None, n_dof_name: str = "the other inputs",
                    **named) -> JointData:
    """Normalise scalar or per-joint boundary values to arrays of one joint count.

    ``None`` values are passed through as ``None``. A value's joint count is its
    length; scalars broadcast. Joint counts that disagree raise ``ValueError``
    naming the argument.
    """
    arrays = {}
    counts = {}
    for name, value in named.items():
        if value is None:
            if not name.startswith("a_"):  # only accelerations may be left free
                raise TypeError(f"`{name}` must be numeric, not None.")
            arrays[name] = None
            continue
        if type(value) is float or type(value) is int:  # the common case, fast
            if type(value) is int and abs(value) > 1e308:
                raise ValueError(f"`{name}` is too large for a float (above 1.8e308).")
            if not math.isfinite(value):
                raise ValueError(f"`{name}` must contain only finite values.")
            if abs(value) > MAX_VALUE:
                _too_large(name, value)
            arrays[name] = np.array(float(value))
            continue
        arr = as_array(value, name)
        if arr.ndim > 1:
            raise ValueError(
                f"`{name}` must be a scalar or a 1-D array of per-joint values, "
                f"got shape {arr.shape}."
            )
        _require_finite(arr, name)
        if arr.size and np.abs(arr).max() > MAX_VALUE:
            _too_large(name, np.abs(arr).max())
        arrays[name] = arr
        if arr.ndim == 1:
            counts[name] = arr.size
    expected = n_dof
    source = n_dof_name
    for name, count in counts.items():
        if count == 0:
            raise ValueError(f"`{name}` must not be empty.")
        if expected is None:
            expected, source = count, f"`{name}`"
        elif count != expected:
            raise ValueError(
                f"`{name}` has {count} joints but {source} has {expected}."
            )
    scalar = not counts and n_dof is None
    m = 1 if expected is None else expected
    out = {}
    for k, v in arrays.items():
        if v is None:
            out[k] = None
        elif v.ndim == 0:
            out[k] = np.full(m, float(v))
        else:
            out[k] = v.astype(float, copy=True)
    return JointData(out, m, scalar)


def as_positions(positions, n: int, name: str = "positions") -> np.ndarray:
    """Validate node positions: shape (n,) or (n, n_dof), finite."""
    q = as_array(positions, name)
    if q.ndim not in (1, 2) or q.shape[0] != n:
        raise ValueError(
            f"`{name}` must have shape ({n},) or ({n}, n_dof) to match `times`, "
            f"got {q.shape}."
        )
    if q.ndim == 2 and q.shape[1] == 0:
        raise ValueError(f"`{name}` must have at least one joint column.")
    _require_finite(q, name)
    return q


def as_count(value, name: str, minimum: int) -> int:
    """An integer option (not a bool) of at least ``minimum``."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {value!r}.")
    return int(value)


def as_flag(value, name: str) -> bool:
    """A ``True`` / ``False`` option (a bool or numpy bool, not a number or a string)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"`{name}` must be True or False, got {value!r}.")
    return bool(value)


def as_positive(value, name: str) -> float:
    """A positive, finite scalar."""
    arr = as_array(value, name)
    if arr.ndim or not np.isfinite(arr) or arr <= 0:
        raise ValueError(f"`{name}` must be a positive finite scalar.")
    return float(arr)


def as_margin(value, name: str) -> float:
    """A relative back-off: a scalar in [0, 0.5)."""
    arr = as_array(value, name)
    if arr.ndim or not (0.0 <= arr < 0.5):
        raise ValueError(f"`{name}` must be a scalar in [0, 0.5).")
    return float(arr)
