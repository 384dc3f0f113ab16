import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

import jerkocp as jk  # noqa: E402
from jerkocp import plotting  # noqa: E402


def test_plot_trajectory_with_limits_and_torque(tmp_path):
    model = jk.robots.load("ur5")
    t = np.linspace(0.0, 1.0, 11)
    s = jk.minimize_jerk(t, np.zeros(6), np.full(6, 0.3))
    lim = jk.Limits.from_model(model)
    fig = plotting.plot_trajectory(s, lim, model)
    assert len(fig.axes) == 5 * 6
    assert fig.axes[0].get_ylabel().startswith("position")
    assert fig.axes[4 * 6].get_ylabel().startswith("torque")
    fig.savefig(tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 10_000
    one = plotting.plot_trajectory(jk.minimize_jerk(t, 0.0, 1.0))
    assert len(one.axes) == 4


def test_paper_figures(tmp_path):
    from jerkocp import paper

    d = paper.fig2_data(0.2)
    assert len(d["methods"]) == 7 and d["dt"] == 0.02
    paths = plotting.save(plotting.plot_fig2(d), tmp_path / "fig2")
    assert [p.suffix for p in paths] == [".png", ".svg"]
    assert all(p.stat().st_size > 10_000 for p in paths)
