"""Figures and animation on a synthetic run (no simulation needed)."""

import re

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import animation  # noqa: E402

from omnihinf.errors import ConfigError  # noqa: E402
from omnihinf.plotting import (  # noqa: E402
    DPI,
    arrow_indices,
    envelope_indices,
    inputs_figure,
    lowpass,
    path_indices,
    plot_run,
    states_figure,
    xy_figure,
)
from omnihinf.presentation.animate import _frames, animate, check_output  # noqa: E402
from omnihinf.sim.simulate import SimResult  # noqa: E402
from omnihinf.sim.trajlog import read_trajectory  # noqa: E402

UNIT = re.compile(r"\((m|m/s|rad|rad/s|mm|mm/s|mrad|mrad/s|s|N m)\)")


def fake_run(K=1500, dt=2e-3, noisy=True, u_max=0.15, seed=0):
    """A circle tracked with a small error, an estimate and noisy torques."""
    rng = np.random.default_rng(seed)
    t = np.arange(K) * dt
    w = 2 * np.pi / (K * dt)
    xr = np.zeros((K, 6))
    xr[:, 0], xr[:, 1] = np.sin(w * t), w * np.cos(w * t)
    xr[:, 2], xr[:, 3] = 1 - np.cos(w * t), w * np.sin(w * t)
    xr[:, 4], xr[:, 5] = 0.5 * np.sin(w * t), 0.5 * w * np.cos(w * t)
    x = xr + 2e-4 * np.sin(7 * t)[:, None]
    xh = x + (1e-4 * rng.standard_normal((K, 6)) if noisy else 0.0)
    u = 0.01 * np.sin(w * t)[:, None] * np.array([1, -1, 0.5, 2]) + (
        2e-3 * rng.standard_normal((K, 4)) if noisy else 0.0
    )
    info = {"reference": "fake", "estimator": "hinf" if noisy else "none", "dt": dt}
    return SimResult(
        t,
        x,
        xr,
        np.zeros((K, 6)),
        xh,
        u,
        u.copy(),
        np.full((K, 3), np.nan),
        np.zeros(K),
        x[-1].copy(),
        dt,
        u_max,
        info,
    )


def _labels_have_units(fig):
    for ax in fig.axes:
        for lab in (ax.get_ylabel(), ax.get_xlabel()):
            if lab:
                assert UNIT.search(lab), lab
    plt.close(fig)


@pytest.mark.parametrize("noisy", [True, False])
def test_figures_have_units_and_error_panels(noisy):
    res = fake_run(noisy=noisy)
    f = states_figure(res)
    assert len(f.axes) == 6  # three states, each with its error panel
    err = f.axes[1].lines[0].get_ydata()  # x error in mm
    assert np.allclose(err, (res.x[:, 0] - res.x_ref[:, 0]) * 1e3)
    assert len(f.axes[1].lines) == (3 if noisy else 2)  # + estimation error, + zero line
    _labels_have_units(f)
    f = inputs_figure(res)
    assert len(f.axes) == 4
    assert len(f.axes[0].lines) == (3 if noisy else 2)  # raw + low-pass (+ zero line)
    assert f.axes[0].get_ylim()[1] < 0.15  # u_max far off scale: stated, not drawn
    assert "% of u_max" in f.axes[0].texts[0].get_text()
    _labels_have_units(f)
    f = xy_figure(res)
    labels = [t.get_text() for t in f.axes[0].get_legend().get_texts()]
    assert {"start", "end", "heading (real)"} <= set(labels)
    _labels_have_units(f)


def test_u_max_drawn_when_near():
    res = fake_run(u_max=0.015)
    f = inputs_figure(res)
    ys = [ln.get_ydata()[0] for ln in f.axes[0].lines if len(set(ln.get_ydata())) == 1]
    assert 0.015 in ys and -0.015 in ys
    plt.close(f)


def test_lowpass_removes_noise_without_lag():
    t = np.arange(5000) * 1e-3
    slow = np.sin(2 * np.pi * 0.5 * t)
    u = (slow + 0.3 * np.sin(2 * np.pi * 150 * t))[:, None]
    y = lowpass(t, u)[:, 0]
    assert np.max(np.abs(y - slow)[200:-200]) < 0.02  # zero phase: no lag at 0.5 Hz
    assert np.std(u[:, 0] - slow) > 0.2


def test_arrow_indices_even_along_path():
    res = fake_run()
    idx = arrow_indices(res.x, 10)
    assert idx[0] == 0 and idx[-1] == res.t.size - 1 and np.all(np.diff(idx) > 0)
    still = np.zeros((50, 6))
    assert len(arrow_indices(still, 5)) == 5


def test_plot_run_and_trajectory_round_trip(tmp_path):
    res = fake_run()
    res.to_csv(tmp_path / "trajectory.csv")
    back = read_trajectory(tmp_path / "trajectory.csv", u_max=0.15)
    assert np.allclose(back.x, res.x, rtol=1e-8, atol=1e-12)
    assert np.allclose(back.u, res.u, rtol=1e-8, atol=1e-12)
    files = plot_run(back, tmp_path / "fig", stem="fake")
    assert all(f.stat().st_size > 5000 for f in files)
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="trajectory: .*header"):
        read_trajectory(tmp_path / "bad.csv")
    with pytest.raises(ConfigError, match="trajectory: file not found"):
        read_trajectory(tmp_path / "none.csv")


def test_frames_cover_the_run():
    t = np.arange(1000) * 1e-3
    idx = _frames(t, speed=2.0, fps=10)
    assert idx[0] == 0 and idx[-1] == 999 and np.all(np.diff(idx) > 0)
    assert len(idx) == 6  # 1 s at 2x speed = 0.5 s of video at 10 fps, plus the last row


def test_animate_gif(tmp_path):
    from PIL import Image

    res = fake_run(K=500)
    out = animate(res, tmp_path / "a.gif", speed=1.0, fps=5, dpi=30)
    with Image.open(out) as im:
        assert im.n_frames == len(_frames(res.t, 1.0, 5))
        assert im.size == (150, 150)
        im.seek(im.n_frames - 1)  # the last frame differs from the first (the robot moved)
        last = np.asarray(im.convert("RGB"))
        im.seek(0)
        assert np.abs(np.asarray(im.convert("RGB")).astype(int) - last).sum() > 0


def test_animate_bad_input(tmp_path, monkeypatch):
    res = fake_run(K=100)
    with pytest.raises(ConfigError, match="out: .*gif or .mp4"):
        animate(res, tmp_path / "a.png")
    with pytest.raises(ConfigError, match="speed"):
        animate(res, tmp_path / "a.gif", speed=0)
    with pytest.raises(ConfigError, match="fps"):
        animate(res, tmp_path / "a.gif", fps=-1)
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    with pytest.raises(ConfigError, match="needs ffmpeg"):
        check_output(tmp_path / "a.mp4")


@pytest.mark.skipif(
    not animation.writers.is_available("ffmpeg"), reason="ffmpeg not on PATH (needed for .mp4)"
)
def test_animate_mp4(tmp_path):
    out = animate(fake_run(K=300), tmp_path / "a.mp4", speed=1.0, fps=5, dpi=30)
    assert out.stat().st_size > 1000


def test_envelope_keeps_every_chunks_extremes():
    rng = np.random.default_rng(1)
    y = np.cumsum(rng.standard_normal(20003))
    y[12345] = 1e3  # a one-sample spike survives
    n = 800
    i = envelope_indices(y, n)
    assert i[0] == 0 and i[-1] == y.size - 1 and np.all(np.diff(i) > 0)
    assert i.size <= 2 * n + 4 and 12345 in i
    c = y.size // n
    for k in range(0, n, 97):  # each chunk's min and max are among the kept samples
        ch = y[k * c : (k + 1) * c]
        kept = y[i[(i >= k * c) & (i < (k + 1) * c)]]
        assert kept.min() == ch.min() and kept.max() == ch.max()
    assert np.array_equal(envelope_indices(y[:100], 50), np.arange(100))  # short: all


def test_path_indices_within_tolerance():
    t = np.linspace(0, 2 * np.pi, 20000)
    xy = np.c_[np.cos(t), np.sin(t)] + 1e-5 * np.random.default_rng(2).standard_normal((t.size, 2))
    tol = 2e-3
    i = path_indices(xy, tol)
    assert i[0] == 0 and i[-1] == t.size - 1 and i.size < t.size / 3
    # every dropped sample lies within tol (per axis) of the last kept one before it
    last = np.maximum.accumulate(np.isin(np.arange(t.size), i) * np.arange(t.size))
    assert np.abs(xy - xy[last]).max() <= tol


@pytest.mark.parametrize("kind", ["xy", "states", "inputs"])
def test_fixed_layout_keeps_every_text_inside_the_figure(kind):
    """The fixed margins leave room for the labels, titles and legends of a long run."""
    res = fake_run(K=20000, dt=1e-3)
    res.x[:, 0] *= 40.0  # wide tick labels (tens of metres)
    fig = {"xy": xy_figure, "states": states_figure, "inputs": inputs_figure}[kind](res)
    fig.canvas.draw()
    bb = fig.get_tightbbox(fig.canvas.get_renderer())  # every drawn artist, inches
    W, H = fig.get_size_inches()
    assert bb.x0 >= -0.01 and bb.y0 >= -0.01 and bb.x1 <= W + 0.01 and bb.y1 <= H + 0.01, bb
    assert max(len(ln.get_xdata()) for ln in fig.axes[0].lines) < 5000  # drawn thinned
    plt.close(fig)


def _pixels(fig):
    fig.set_dpi(DPI)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


@pytest.mark.parametrize("builder", [xy_figure, states_figure, inputs_figure])
def test_reused_figure_draws_the_same_image_as_a_new_one(builder):
    """A figure drawn again for another run (plot_run's reuse) equals a new figure of it."""
    a = fake_run(K=3000, noisy=True, u_max=0.015, seed=3)  # u_max drawn
    b = fake_run(K=2000, dt=3e-3, noisy=False, seed=4)  # other length, limits, no estimate
    b.x[:, 2] *= 5.0
    b.info["reference"] = "other"
    new = _pixels(builder(b))
    fig = builder(a)
    first = _pixels(fig)
    again = _pixels(builder(b, fig=fig))
    assert not np.array_equal(first, new)
    assert np.array_equal(again, new)
    plt.close("all")


def test_plot_run_reuses_its_figures(tmp_path):
    from PIL import Image

    a, b = fake_run(seed=5), fake_run(K=900, noisy=False, seed=6)
    plot_run(a, tmp_path / "a", stem="a")
    reused = plot_run(b, tmp_path / "b", stem="b")
    from omnihinf import plotting

    plotting._KEPT.clear()
    fresh = plot_run(b, tmp_path / "c", stem="b")
    for f, g in zip(reused, fresh):
        with Image.open(f) as im, Image.open(g) as jm:
            assert np.array_equal(np.asarray(im), np.asarray(jm)), f.name
    assert plt.get_fignums() == []  # kept figures are out of pyplot's list
