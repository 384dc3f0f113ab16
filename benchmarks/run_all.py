"""``make bench``: every benchmark in one run, written to docs/benchmarks.md and
docs/figures/, with the machine and the library versions.

``python benchmarks/run_all.py [--quick] [--out docs/benchmarks.md]``
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import bench_batch  # noqa: E402
import bench_closed_form  # noqa: E402
import bench_first_use  # noqa: E402
import bench_nlp  # noqa: E402
import bench_smoothness  # noqa: E402
import bench_waypoints  # noqa: E402
from _common import machine, machine_md, save_figure  # noqa: E402


def _scaling_plot(res, figdir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5))
    labels = {"projection": "projection, O(n)", "dense": "paper's dense route",
              "sparse_kkt": "sparse KKT", "ipopt": "Ipopt (no limits)",
              "nelder_mead": "Nelder-Mead"}
    for key, label in labels.items():
        pts = [(r["n"], r[key]["time"]) for r in res["scaling"] if key in r]
        if pts:
            n, t = zip(*pts, strict=True)
            ax.loglog(n, t, "-o", ms=4, label=label)
    ax.set_xlabel("nodes n")
    ax.set_ylabel("time per solve [s]")
    ax.set_title("Closed form against the alternatives")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return save_figure(fig, figdir, "scaling.png", "scaling")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="tiny sizes (the smoke test)")
    ap.add_argument("--out", default="docs/benchmarks.md")
    a = ap.parse_args(argv)
    out = Path(a.out)
    figdir = out.parent / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    m = machine()
    print("machine:", machine_md(m))
    t0 = time.perf_counter()
    cf = bench_closed_form.run(a.quick)
    nlp = bench_nlp.run(a.quick)
    sm = bench_smoothness.run(a.quick)
    wp = bench_waypoints.run(a.quick)
    bt = bench_batch.run(a.quick)
    fu = bench_first_use.run(a.quick)
    total = time.perf_counter() - t0
    parts = [
        "# Benchmarks", "",
        f"Measured by `make bench` (`benchmarks/run_all.py`{' --quick' if a.quick else ''}) "
        f"on {datetime.date.today().isoformat()}, all in one process run of "
        f"{total:.0f} s, on: {machine_md(m)}.", "",
        "Medians after a warm-up; both sides of every ratio measured in the same run. "
        "These machines are shared: expect a few tens of percent of noise on absolute "
        "times, less on ratios.", "",
        bench_closed_form.markdown(cf), "", _scaling_plot(cf, figdir), "",
        bench_nlp.markdown(nlp), "",
        bench_smoothness.markdown(sm, figdir), "",
        bench_waypoints.markdown(wp, figdir), "",
        bench_batch.markdown(bt), "",
        bench_first_use.markdown(fu), "",
    ]
    text = "\n".join(parts)
    out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
