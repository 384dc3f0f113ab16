"""How often the waypoint problems solve on random everyday inputs, checked by code of
its own (not the library's check): random walks for ``TimeJerkProblem`` (velocity,
acceleration and jerk limits in four mixes, ``time_weight`` 0.1-1000, ``subdivisions``
1 and 4) and for ``time_optimal`` (moving starts, free end accelerations, ``slack``).
Every returned motion must pass its waypoints (1e-8), start in the given state, and meet
every limit on its exact per-interval peaks and on 1000 samples per interval.

Run ``python benchmarks/robustness.py [--cases N] [--workers K]``; it prints one line per
family: solved, failed (with the errors), the checks that failed, and the wall times.
docs/theory.md ("Free durations") quotes its numbers.
"""

from __future__ import annotations

import argparse
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import jerkocp as jk

SAMPLES = 1000  # per interval, for the sampled peaks
RTOL = 1e-6  # allowed relative excess of a limit


def peaks(traj):
    """|v|, |a|, |j| per joint of a piecewise cubic: the exact extrema from its
    coefficients, and ``SAMPLES`` samples per interval (the larger of the two)."""
    c = traj.c if traj.c.ndim == 3 else traj.c[..., None]
    h = np.diff(traj.x)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.clip(np.nan_to_num(-c[1] / (3 * c[0])), 0.0, h)
    v_ext = np.abs(3 * c[0] * tau**2 + 2 * c[1] * tau + c[2]).max(0)
    s = h[:, :, None] * np.linspace(0.0, 1.0, SAMPLES)
    cc = [x[..., None] for x in c]
    v = np.abs(3 * cc[0] * s**2 + 2 * cc[1] * s + cc[2]).max(axis=(0, 2))
    a = np.abs(6 * cc[0] * s + 2 * cc[1]).max(axis=(0, 2))
    return np.maximum(v, v_ext), a, np.abs(6 * c[0]).max(0)


def walk(rng, n_max):
    m, n = int(rng.integers(1, 7)), int(rng.integers(3, n_max))
    w = np.cumsum(rng.normal(size=(n, m)), axis=0)
    return w, float(np.abs(np.diff(w, axis=0)).max())


def time_jerk_case(seed):
    """A random walk with one of four limit mixes (v, v+a, v+a+j, j), scaled to its
    largest move per waypoint, ``time_weight`` 0.1-1000, ``subdivisions`` 1 or 4."""
    r = np.random.default_rng([11, seed])
    w, mv = walk(r, 21)
    mix = ("v", "va", "vaj", "j")[seed % 4]
    lim = {}
    if "v" in mix:
        lim["max_velocity"] = mv * 10 ** r.uniform(-0.7, 0.3)
    if "a" in mix:
        lim["max_acceleration"] = mv * 10 ** r.uniform(-0.5, 0.5)
    if "j" in mix:
        lim["max_jerk"] = mv * 10 ** r.uniform(0.0, 1.5)
    tw, sub = float(10 ** r.uniform(-1, 3)), (1, 4)[(seed // 4) % 2]
    return w, lim, dict(v_start=0.0), lambda: jk.TimeJerkProblem(
        w, time_weight=tw, limits=jk.Limits(**lim), subdivisions=sub).solve()


def time_optimal_case(seed):
    """A random walk with velocity, acceleration and jerk limits, a moving start half of
    the time, free end accelerations 30 % of the time each, ``slack`` 0 / 5 % / 50 %."""
    r = np.random.default_rng([13, seed])
    w, mv = walk(r, 16)
    m = w.shape[1]
    lim = dict(max_velocity=mv * 10 ** r.uniform(-0.5, 0.5),
               max_acceleration=mv * 10 ** r.uniform(-0.3, 0.7),
               max_jerk=mv * 10 ** r.uniform(0.0, 1.5))
    v0 = r.uniform(-0.8, 0.8, m) * lim["max_velocity"] if r.random() < 0.5 else 0.0
    a0 = None if r.random() < 0.3 else 0.0
    a1 = None if r.random() < 0.3 else 0.0
    slack = float(r.choice([0.0, 0.0, 0.05, 0.5]))
    return w, lim, dict(v_start=v0), lambda: jk.time_optimal(
        w, limits=jk.Limits(**lim), v_start=v0, a_start=a0, a_end=a1, slack=slack)


FAMILIES = {"TimeJerkProblem": time_jerk_case, "time_optimal": time_optimal_case}


def run(family, seed):
    """``(solved, error or None, failed checks, seconds)`` of one case."""
    w, lim, ends, solve = FAMILIES[family](seed)
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = solve()
    except (jk.SolverError, jk.InfeasibleError, ValueError) as exc:
        return False, f"{type(exc).__name__}: {str(exc)[:80]}", [], time.perf_counter() - t0
    elapsed = time.perf_counter() - t0
    traj, failed = sol.trajectory, []
    scale = max(1.0, float(np.abs(w).max()))
    if np.abs(np.reshape(traj(sol.waypoint_times), w.shape) - w).max() > 1e-8 * scale:
        failed.append("waypoints")
    v0 = np.broadcast_to(ends["v_start"], (w.shape[1],))
    if np.abs(np.reshape(traj(traj.x[0], 1), -1) - v0).max() > 1e-8 * max(1.0, *np.abs(v0)):
        failed.append("v_start")
    for got, key in zip(peaks(traj), ("max_velocity", "max_acceleration", "max_jerk"),
                        strict=True):
        if key in lim and np.any(got > lim[key] * (1 + RTOL)):
            failed.append(key)
    return True, None, failed, elapsed


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=80, help="cases per family (default 80)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    args = ap.parse_args(argv)
    with ProcessPoolExecutor(args.workers) as ex:
        for family in FAMILIES:
            t0 = time.perf_counter()
            res = list(ex.map(run, [family] * args.cases, range(args.cases)))
            wall = time.perf_counter() - t0
            errors = [(s, r[1]) for s, r in enumerate(res) if not r[0]]
            bad = [(s, r[2]) for s, r in enumerate(res) if r[0] and r[2]]
            times = [r[3] for r in res]
            print(f"{family}: {args.cases - len(errors)} of {args.cases} solved, "
                  f"{len(bad)} of them failing a check; solve time {sum(times):.1f} s in "
                  f"all, {max(times):.2f} s at most; wall {wall:.1f} s")
            for seed, err in errors:
                print(f"  seed {seed}: {err}")
            for seed, checks in bad:
                print(f"  seed {seed}: failed {', '.join(checks)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
