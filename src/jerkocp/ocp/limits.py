"""Kinematic and torque limits, normalised once (scalar -> per joint)."""

from __future__ import annotations

import numpy as np

from .._validation import as_array

__all__ = ["Limits"]

_POSITIVE = ("max_velocity", "max_acceleration", "max_jerk", "max_torque")
_POSITION = ("min_position", "max_position")
FIELDS = _POSITIVE + _POSITION
#: above this a URDF / Pinocchio limit means "no limit"
_UNLIMITED = 1e300


class Limits:
    """Symmetric bounds on velocity, acceleration, jerk and torque, and position bounds.

    SI units throughout (rad, rad/s, rad/s^2, rad/s^3, N m; m and N for prismatic
    joints). Each bound is ``None`` (no limit), a scalar for every joint, or a
    per-joint array; the joint count is checked against the problem when the
    limits are used (:meth:`resolve`).

    Parameters
    ----------
    max_velocity, max_acceleration, max_jerk, max_torque : float or array_like, optional
        Positive, finite magnitudes: ``|v| <= max_velocity`` and so on.
    min_position, max_position : float or array_like, optional
        Finite position bounds with ``min_position < max_position``.

    Examples
    --------
    >>> from jerkocp import Limits
    >>> lim = Limits(max_velocity=0.5, max_torque=[100.0, 50.0])
    >>> lim.resolve(2).max_velocity
    array([0.5, 0.5])
    >>> Limits(max_velocity=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: `max_velocity` must be positive and finite, got -1.0.
    """

    __slots__ = FIELDS

    def __init__(self, max_velocity=None, max_acceleration=None, max_jerk=None,
                 max_torque=None, min_position=None, max_position=None):
        values = dict(max_velocity=max_velocity, max_acceleration=max_acceleration,
                      max_jerk=max_jerk, max_torque=max_torque, min_position=min_position,
                      max_position=max_position)
        sizes = {}
        for name, value in values.items():
            if value is None:
                object.__setattr__(self, name, None)
                continue
            arr = as_array(value, name)
            if arr.ndim > 1:
                raise ValueError(f"`{name}` must be a scalar or a 1-D per-joint array, "
                                 f"got shape {arr.shape}.")
            if arr.ndim == 1:
                if arr.size == 0:
                    raise ValueError(f"`{name}` must not be empty.")
                sizes[name] = arr.size
            if name in _POSITIVE:
                if not np.all(np.isfinite(arr) & (arr > 0)):
                    shown = arr.tolist() if arr.ndim else float(arr)
                    raise ValueError(f"`{name}` must be positive and finite, got {shown}.")
            elif not np.all(np.isfinite(arr)):
                raise ValueError(f"`{name}` must be finite.")
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if len(set(sizes.values())) > 1:
            raise ValueError(f"per-joint limits disagree on the joint count: {sizes}.")
        lo, hi = self.min_position, self.max_position
        if lo is not None and hi is not None and not np.all(lo < hi):
            raise ValueError("`min_position` must be less than `max_position` for every joint.")

    def __setattr__(self, name, value):
        raise AttributeError("Limits are immutable; use `replace(**fields)`.")

    @property
    def n_dof(self):
        """Joint count implied by per-joint fields, or ``None`` when all are scalars."""
        for name in FIELDS:
            v = getattr(self, name)
            if v is not None and v.ndim == 1:
                return v.size
        return None

    @property
    def kinematic(self) -> bool:
        """True when any velocity, acceleration, jerk or position bound is set."""
        return any(getattr(self, k) is not None for k in FIELDS if k != "max_torque")

    def is_empty(self) -> bool:
        return all(getattr(self, k) is None for k in FIELDS)

    def replace(self, **fields) -> Limits:
        """A copy with some fields replaced (``None`` removes a limit)."""
        unknown = set(fields) - set(FIELDS)
        if unknown:
            raise TypeError(f"unknown limit field(s) {sorted(unknown)}; known: {FIELDS}.")
        cur = {k: getattr(self, k) for k in FIELDS}
        cur.update(fields)
        return Limits(**cur)

    def resolve(self, n_dof: int) -> Limits:
        """These limits with every field broadcast to ``n_dof`` joints.

        Raises ``ValueError`` naming the field whose joint count differs.
        """
        out = {}
        for name in FIELDS:
            v = getattr(self, name)
            if v is None:
                out[name] = None
            elif v.ndim == 1 and v.size != n_dof:
                raise ValueError(f"`{name}` has {v.size} joints but the problem has {n_dof}.")
            else:
                out[name] = np.broadcast_to(v, (n_dof,)).copy()
        return Limits(**out)

    @classmethod
    def from_model(cls, model, **overrides) -> Limits:
        """Limits read from a ``pinocchio.Model`` (its URDF's velocity, effort and
        position limits); keyword ``overrides`` replace single fields.

        Joints whose URDF gives no limit (Pinocchio stores an infinite or huge value)
        must be overridden, else ``ValueError`` names the field.

        Examples
        --------
        >>> import jerkocp as jk
        >>> lim = jk.Limits.from_model(jk.robots.load("ur5"), max_jerk=50.0)
        >>> lim.max_torque.tolist()
        [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
        """
        for attr in ("velocityLimit", "effortLimit", "lowerPositionLimit",
                     "upperPositionLimit"):
            if not hasattr(model, attr):
                raise TypeError("`model` must be a pinocchio.Model.")
        unknown = set(overrides) - set(FIELDS)
        if unknown:
            raise TypeError(f"unknown limit field(s) {sorted(unknown)}; known: {FIELDS}.")
        read = {
            "max_velocity": np.asarray(model.velocityLimit, dtype=float),
            "max_torque": np.asarray(model.effortLimit, dtype=float),
            "min_position": np.asarray(model.lowerPositionLimit, dtype=float),
            "max_position": np.asarray(model.upperPositionLimit, dtype=float),
        }
        fields = {}
        for name, arr in read.items():
            if name in overrides:
                continue
            bad = ~np.isfinite(arr) | (np.abs(arr) >= _UNLIMITED)
            if name in _POSITIVE:
                bad |= arr <= 0
            if np.all(bad):
                fields[name] = None  # the URDF sets no such limit
            elif np.any(bad):
                raise ValueError(
                    f"the model gives no `{name}` for joint(s) {np.flatnonzero(bad).tolist()}; "
                    f"pass `{name}=...` to override."
                )
            else:
                fields[name] = arr
        fields.update(overrides)
        return cls(**fields)

    def __repr__(self):
        parts = []
        for name in FIELDS:
            v = getattr(self, name)
            if v is not None:
                parts.append(f"{name}={v.tolist() if v.ndim else float(v)!r}")
        return f"Limits({', '.join(parts)})"

    def __eq__(self, other):
        if not isinstance(other, Limits):
            return NotImplemented
        for name in FIELDS:
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b)):
                return False
        return True

    __hash__ = None
