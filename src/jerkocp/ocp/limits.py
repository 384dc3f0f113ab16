"""Kinematic and torque limits, normalised once (scalar -> per joint).

The fields are those of the registered limit kinds (:mod:`jerkocp.ocp.constraints`):
``max_velocity``, ``max_acceleration``, ``max_jerk``, ``max_torque``, ``min_position``,
``max_position``, and any a new kind registers.
"""

from __future__ import annotations

import numpy as np

from .._validation import as_array
from .constraints import registered

__all__ = ["Limits"]

#: above this a URDF / Pinocchio limit means "no limit"
_UNLIMITED = 1e300


def _fields():
    return {f.name: f.role for kind in registered() for f in kind.fields}


class Limits:
    """Symmetric bounds on velocity, acceleration, jerk and torque, and position bounds.

    SI units throughout (rad, rad/s, rad/s^2, rad/s^3, N m; m and N for prismatic
    joints). Each bound is ``None`` (no limit), a scalar for every joint, or a
    per-joint array; ``inf`` in a per-joint array means "no limit on that joint" (and
    ``-inf`` for ``min_position``), the CasADi and scipy convention. The joint count is
    checked against the problem when the limits are used (:meth:`resolve`).

    Parameters
    ----------
    max_velocity, max_acceleration, max_jerk, max_torque : float or array_like, optional
        Positive magnitudes: ``|v| <= max_velocity`` and so on.
    min_position, max_position : float or array_like, optional
        Position bounds with ``min_position < max_position`` on every joint.
    **more
        Fields of limit kinds registered by extensions.

    Examples
    --------
    >>> import numpy as np
    >>> from jerkocp import Limits
    >>> lim = Limits(max_velocity=0.5, max_torque=[100.0, np.inf])
    >>> lim.resolve(2).max_velocity
    array([0.5, 0.5])
    >>> lim.max_torque
    array([100.,  inf])
    >>> Limits(max_velocity=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: `max_velocity` must be positive (inf: no limit), got -1.0.
    """

    def __init__(self, max_velocity=None, max_acceleration=None, max_jerk=None,
                 max_torque=None, min_position=None, max_position=None, **more):
        roles = _fields()
        unknown = set(more) - set(roles)
        if unknown:
            raise TypeError(f"unknown limit field(s) {sorted(unknown)}; known: "
                            f"{tuple(roles)}.")
        given = dict(max_velocity=max_velocity, max_acceleration=max_acceleration,
                     max_jerk=max_jerk, max_torque=max_torque, min_position=min_position,
                     max_position=max_position, **more)
        values, sizes = {}, {}
        for name, role in roles.items():
            arr = self._check(name, role, given.get(name))
            values[name] = arr
            if arr is not None and arr.ndim == 1:
                sizes[name] = arr.size
        if len(set(sizes.values())) > 1:
            raise ValueError(f"per-joint limits disagree on the joint count: {sizes}.")
        lo, hi = values.get("min_position"), values.get("max_position")
        if lo is not None and hi is not None and not np.all(lo < hi):
            raise ValueError("`min_position` must be less than `max_position` for every joint.")
        object.__setattr__(self, "_values", values)

    @staticmethod
    def _check(name, role, value):
        if value is None:
            return None
        arr = as_array(value, name)
        if arr.ndim > 1:
            raise ValueError(f"`{name}` must be a scalar or a 1-D per-joint array, "
                             f"got shape {arr.shape}.")
        if arr.ndim == 1 and arr.size == 0:
            raise ValueError(f"`{name}` must not be empty.")
        shown = arr.tolist() if arr.ndim else float(arr)
        if np.any(np.isnan(arr)):
            raise ValueError(f"`{name}` must not be NaN (inf: no limit), got {shown}.")
        if role == "magnitude" and not np.all(arr > 0):
            raise ValueError(f"`{name}` must be positive (inf: no limit), got {shown}.")
        if role == "lower" and np.any(arr == np.inf):
            raise ValueError(f"`{name}` must be finite or -inf (no limit), got {shown}.")
        if role == "upper" and np.any(arr == -np.inf):
            raise ValueError(f"`{name}` must be finite or inf (no limit), got {shown}.")
        if role == "magnitude" and np.all(np.isinf(arr)) and arr.ndim == 0:
            return None  # a scalar inf: no limit at all
        arr = arr.copy()
        arr.setflags(write=False)
        return arr

    def __getattr__(self, name):
        values = self.__dict__.get("_values")
        if values is not None and name in values:
            return values[name]
        raise AttributeError(f"'Limits' object has no attribute {name!r}")

    def __setattr__(self, name, value):
        raise AttributeError("Limits are immutable; use `replace(**fields)`.")

    def __getstate__(self):
        return {k: None if v is None else np.asarray(v) for k, v in self._values.items()}

    def __setstate__(self, state):
        object.__setattr__(self, "_values", {})
        fresh = Limits(**state)
        object.__setattr__(self, "_values", fresh._values)

    @property
    def fields(self) -> dict:
        """Every field with its value (``None`` where unset)."""
        return dict(self._values)

    @property
    def n_dof(self):
        """Joint count implied by per-joint fields, or ``None`` when all are scalars."""
        for v in self._values.values():
            if v is not None and v.ndim == 1:
                return v.size
        return None

    def is_empty(self) -> bool:
        return all(v is None for v in self._values.values())

    def replace(self, **fields) -> Limits:
        """A copy with some fields replaced (``None`` removes a limit)."""
        unknown = set(fields) - set(self._values)
        if unknown:
            raise TypeError(f"unknown limit field(s) {sorted(unknown)}; known: "
                            f"{tuple(self._values)}.")
        cur = dict(self._values)
        cur.update(fields)
        return Limits(**cur)

    def resolve(self, n_dof: int) -> Limits:
        """These limits with every field broadcast to ``n_dof`` joints.

        Raises ``ValueError`` naming the field whose joint count differs.
        """
        out = {}
        for name, v in self._values.items():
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

        A joint whose URDF gives no limit (Pinocchio stores 0, an infinite or a huge
        value) gets ``inf`` ("no limit on that joint"); a continuous joint has no
        position limit. Fields no joint limits are ``None``.

        Examples
        --------
        >>> import jerkocp as jk
        >>> lim = jk.Limits.from_model(jk.robots.load("ur5"), max_jerk=50.0)
        >>> lim.max_torque.tolist()
        [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
        """
        for attr in ("velocityLimit", "effortLimit", "lowerPositionLimit",
                     "upperPositionLimit", "joints"):
            if not hasattr(model, attr):
                raise TypeError("`model` must be a pinocchio.Model.")
        unknown = set(overrides) - set(_fields())
        if unknown:
            raise TypeError(f"unknown limit field(s) {sorted(unknown)}; known: "
                            f"{tuple(_fields())}.")
        from ..dynamics import joint_coordinates

        coords = joint_coordinates(model)  # per velocity coordinate: (idx_q, continuous)
        lower = np.asarray(model.lowerPositionLimit, dtype=float)
        upper = np.asarray(model.upperPositionLimit, dtype=float)
        lo = np.array([-np.inf if cont else lower[iq] for iq, cont in coords])
        hi = np.array([np.inf if cont else upper[iq] for iq, cont in coords])
        none_given = ~np.isfinite(lo) | ~np.isfinite(hi) | (np.abs(lo) >= _UNLIMITED) \
            | (np.abs(hi) >= _UNLIMITED) | (lo >= hi)
        lo[none_given], hi[none_given] = -np.inf, np.inf
        read = {"min_position": lo, "max_position": hi}
        for name, attr in (("max_velocity", "velocityLimit"), ("max_torque", "effortLimit")):
            arr = np.asarray(getattr(model, attr), dtype=float).copy()
            arr[~np.isfinite(arr) | (arr <= 0) | (arr >= _UNLIMITED)] = np.inf
            read[name] = arr
        fields = {}
        for name, arr in read.items():
            if name in overrides:
                continue
            unlimited = np.isinf(arr)
            fields[name] = None if np.all(unlimited) else arr
        fields.update(overrides)
        return cls(**fields)

    def __repr__(self):
        parts = []
        for name, v in self._values.items():
            if v is not None:
                parts.append(f"{name}={v.tolist() if v.ndim else float(v)!r}")
        return f"Limits({', '.join(parts)})"

    def __eq__(self, other):
        if not isinstance(other, Limits):
            return NotImplemented
        for name in set(self._values) | set(other._values):
            a, b = self._values.get(name), other._values.get(name)
            if (a is None) != (b is None) or (a is not None and not np.array_equal(a, b)):
                return False
        return True

    __hash__ = None
