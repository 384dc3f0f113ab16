"""Hypothesis strategies and settings profiles for the property tests (issue 12).

Two profiles, chosen by the ``HYPOTHESIS_PROFILE`` environment variable:

``ci`` (the default)
    A few examples per property, derandomised (the same examples on every run and
    every machine, no example database): part of ``make test``, well under a minute.
``fuzz``
    Random seeds, many examples, the example database on: ``make fuzz`` runs rounds
    of it for about ten minutes (docs/fuzzing.md).

Each property takes its own example count from :func:`budget`, so that the cheap
closed-form properties see many more cases than the NLP ones.
"""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, Phase, assume, settings
from hypothesis import strategies as st

__all__ = ["PROFILE", "FUZZ", "budget", "log_uniform", "start_times", "grids", "joint_counts",
           "boundary_data", "factors", "Boundary", "NLP_MAX_N", "NLP_MAX_DOF", "TORQUE_MAX_N"]

_SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]

# the CI run does not shrink (a failure is reproducible anyway: derandomised), so a new
# failure costs no more time than a pass
settings.register_profile("ci", max_examples=10, deadline=None, derandomize=True,
                          database=None, print_blob=True, suppress_health_check=_SLOW_OK,
                          phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target])
# the fuzz rounds skip the explicit examples (the bugs already found and reported) so
# that every property keeps generating new cases
settings.register_profile("fuzz", max_examples=1000, deadline=None, derandomize=False,
                          print_blob=True, suppress_health_check=_SLOW_OK,
                          phases=[p for p in Phase if p is not Phase.explicit])

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "fuzz"):
    raise ValueError(f"HYPOTHESIS_PROFILE must be 'ci' or 'fuzz', got {PROFILE!r}.")
FUZZ = PROFILE == "fuzz"
#: how many examples of each property one fuzz round runs, per CI example
FUZZ_FACTOR = int(os.environ.get("JERKOCP_FUZZ_FACTOR", "4"))

#: NLP sizes: the build time grows with n * n_dof, so the CI profile keeps them small
NLP_MAX_N = 400 if FUZZ else 40
NLP_MAX_DOF = 7 if FUZZ else 3
TORQUE_MAX_N = 60 if FUZZ else 16


def budget(ci: int, fuzz: int | None = None):
    """Settings of one property: ``ci`` examples in the CI profile, ``fuzz`` (default
    ``FUZZ_FACTOR * ci``) in a fuzz round."""
    n = (FUZZ_FACTOR * ci if fuzz is None else fuzz) if FUZZ else ci
    return settings(settings.get_profile(PROFILE), max_examples=n)


# ------------------------------------------------------------------------------ numbers
def log_uniform(lo: float, hi: float):
    """Floats spread evenly in ``log10`` between ``lo`` and ``hi`` (both included)."""
    a, b = np.log10(lo), np.log10(hi)
    return st.floats(a, b, allow_nan=False, allow_infinity=False).map(
        lambda e: float(min(max(10.0**e, lo), hi)))


def start_times():
    """Where a grid starts: zero, ordinary times, or far from zero (the grid must then
    survive rounding: :func:`grids` rejects grids whose steps collapse)."""
    return st.one_of(st.just(0.0),
                     st.floats(-10.0, 10.0, allow_nan=False),
                     st.floats(-1e4, 1e4, allow_nan=False),
                     log_uniform(1e4, 1e7).flatmap(lambda x: st.sampled_from([x, -x])))


_PATTERNS = ("uniform", "random", "geometric", "spike", "alternating", "two-scale")


@st.composite
def grids(draw, min_n=2, max_n=2000, max_ratio=1e5, min_duration=1e-3, max_duration=1e3):
    """A strictly increasing time grid ``t`` (ndarray): ``n`` in ``[min_n, max_n]``, a
    duration log-uniform in ``[min_duration, max_duration]`` s, a start anywhere, and
    steps whose largest/smallest ratio is up to ``max_ratio``, in one of several
    patterns (uniform; random log-uniform; a geometric progression; one tiny or huge
    step; alternating long and short; a fine half next to a coarse one)."""
    n = draw(st.integers(min_n, max_n))
    T = draw(log_uniform(min_duration, max_duration))
    t0 = draw(start_times())
    m = n - 1
    pattern = "uniform" if m == 1 else draw(st.sampled_from(_PATTERNS))
    ratio = 1.0 if pattern == "uniform" else draw(log_uniform(1.0, max_ratio))
    if pattern == "uniform":
        w = np.ones(m)
    elif pattern == "random":
        seed = draw(st.integers(0, 2**32 - 1))
        w = ratio ** np.random.default_rng(seed).uniform(0.0, 1.0, m)
        w[np.argmin(w)], w[np.argmax(w)] = 1.0, ratio  # the ratio is reached exactly
    elif pattern == "geometric":
        w = ratio ** (np.arange(m) / (m - 1))
        if draw(st.booleans()):
            w = w[::-1]
    elif pattern == "spike":
        w = np.ones(m)
        w[draw(st.integers(0, m - 1))] = ratio if draw(st.booleans()) else 1.0 / ratio
    elif pattern == "alternating":
        w = np.where(np.arange(m) % 2 == 0, 1.0, ratio)
    else:  # two-scale
        k = draw(st.integers(1, m - 1))
        w = np.r_[np.ones(k), np.full(m - k, ratio)]
        if draw(st.booleans()):
            w = w[::-1]
    s = np.r_[0.0, np.cumsum(w)]
    t = t0 + T * (s / s[-1])
    assume(bool(np.all(np.diff(t) > 0.0)))  # a start far from 0 may collapse steps
    return t


def joint_counts(max_dof=7):
    """Joint counts: ``None`` (scalar data, a spline without a joint axis) or 1..max_dof."""
    return st.one_of(st.none(), st.integers(1, max_dof))


# ------------------------------------------------------------------------ boundary data
class Boundary:
    """Boundary data of one problem, as given to the library (``kwargs``: scalars or
    per-joint lists, mixed) and normalised (``arrays``: each (m,) or None).

    Attributes
    ----------
    kwargs : dict
        ``q_start, q_end, v_start, v_end, a_start, a_end`` as passed.
    m : int
        Joint count (1 for scalar data).
    scalar : bool
        True when every value is a scalar (the spline has no joint axis).
    """

    KEYS = ("q_start", "q_end", "v_start", "v_end", "a_start", "a_end")

    def __init__(self, kwargs, m, scalar, duration):
        self.kwargs = kwargs
        self.m = m
        self.scalar = scalar
        self.duration = duration
        self.arrays = {k: None if v is None else np.broadcast_to(np.asarray(v, float), (m,))
                       for k, v in kwargs.items()}

    @property
    def n_fixed(self):
        return sum(self.kwargs[k] is not None for k in ("a_start", "a_end"))

    def scale(self):
        """Per-joint position scale ``Q`` (m,): the largest of the end positions and
        ``|v| T``, ``|a| T^2`` (at least 1e-6 of the largest joint's); a boundary error
        is relative to ``Q``, ``Q / T`` and ``Q / T^2`` for positions, velocities and
        accelerations."""
        T = self.duration
        a = self.arrays
        parts = [np.abs(a["q_start"]), np.abs(a["q_end"]), np.abs(a["v_start"]) * T,
                 np.abs(a["v_end"]) * T]
        parts += [np.abs(a[k]) * T * T for k in ("a_start", "a_end") if a[k] is not None]
        Q = np.max(parts, axis=0)
        # a joint whose data is (all but) zero is measured against a millionth of the
        # largest joint's scale: relative to zero, any rounding would be infinite
        return np.maximum(Q, max(1e-6 * float(Q.max()), 1e-300))

    def scaled_time(self, c):
        """The same data for the time axis scaled by ``c``: velocities ``/ c``,
        accelerations ``/ c^2``."""
        out = {}
        for k, v in self.kwargs.items():
            p = {"q": 0, "v": 1, "a": 2}[k[0]]
            if v is None:
                out[k] = None
            elif np.ndim(v) == 0:
                out[k] = float(v) / c**p
            else:
                out[k] = [float(x) / c**p for x in v]
        return Boundary(out, self.m, self.scalar, self.duration * c)

    def __repr__(self):
        return f"Boundary({self.kwargs!r})"


def _value(draw, m, per_joint, unit, spread):
    """One boundary value: a scalar, or a per-joint list of ``m`` entries, in ``unit``."""
    elem = st.floats(-spread, spread, allow_nan=False, allow_infinity=False)
    if per_joint and (m > 1 or draw(st.booleans())):
        return [float(x) * unit for x in draw(st.lists(elem, min_size=m, max_size=m))]
    return float(draw(elem)) * unit


@st.composite
def boundary_data(draw, duration, m=None, *, rest=False, accelerations="any", max_dof=7,
                  zero_accelerations=False):
    """Boundary data for a motion of ``duration`` s on ``m`` joints (``None``: drawn,
    scalar data included).

    Positions are of size ``P`` (log-uniform 1e-3..1e3 rad), the start offset up to
    ``P`` and the displacement up to ``2 P``; velocities up to ``3 P / T``, fixed
    accelerations up to ``20 P / T^2``. ``rest``: zero end velocities.
    ``accelerations``: ``"free"``, ``"fixed"`` (both ends) or ``"any"`` (each end
    free or fixed). ``zero_accelerations``: fixed ones are 0.
    """
    if m is None:
        m = draw(joint_counts(max_dof))
    scalar = m is None
    m = 1 if scalar else m
    per = not scalar
    T = duration
    P = draw(log_uniform(1e-3, 1e3))
    q0 = _value(draw, m, per, P, 1.0)
    dq = np.asarray(_value(draw, m, per, P, 2.0))
    if per and np.ndim(q0) == 0 and dq.ndim == 0:
        dq = np.full(m, float(dq))  # per-joint data needs one per-joint value
    q1 = np.asarray(q0) + dq
    q1 = q1.tolist() if q1.ndim else float(q1)
    kw = {"q_start": q0, "q_end": q1}
    for k in ("v_start", "v_end"):
        kw[k] = 0.0 if rest else _value(draw, m, per, P / T, 3.0)
    for k in ("a_start", "a_end"):
        fixed = {"free": False, "fixed": True}.get(accelerations)
        if fixed is None:
            fixed = draw(st.booleans())
        if not fixed:
            kw[k] = None
        elif zero_accelerations:
            kw[k] = 0.0
        else:
            kw[k] = _value(draw, m, per, P / T**2, 20.0)
    scalar = all(np.ndim(v) == 0 for v in kw.values() if v is not None)
    return Boundary(kw, m, scalar, T)


def factors(lo, hi, m, *, none_ok=True, inf_ok=True):
    """A limit factor per joint (a list of ``m`` floats, log-uniform in ``[lo, hi]``,
    ``inf`` for a joint without the limit), or ``None`` (the limit not set)."""
    per = st.lists(st.one_of(log_uniform(lo, hi), st.just(np.inf)) if inf_ok
                   else log_uniform(lo, hi), min_size=m, max_size=m)
    strat = st.one_of(log_uniform(lo, hi).map(lambda f: [f] * m), per)
    return st.one_of(st.none(), strat) if none_ok else strat
