"""Sweep points, chunk determinism, Parquet dataset, resume, report (in this process)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omnihinf import ConfigError
from omnihinf.experiments.points import Chunk, Point, chunks_of, run_chunk
from omnihinf.experiments.sweep import make_points, parse_grid, parse_ranges

pytestmark = pytest.mark.dist  # Parquet (pyarrow) and pandas come with the 'dist' extra

DUR = 0.6  # s per robot: short runs, same code path as full ones


def _strip(cols: dict) -> dict:
    return {k: v for k, v in cols.items() if k != "wall_s"}


def test_grid_and_latin_hypercube_points():
    g = parse_grid(["rho_ratio=1.5,2,4", "q_scale=0.3,1", "path=path1,path3"])
    assert g["rho_ratio"] == [1.5, 2.0, 4.0] and g["path"] == ["path1", "path3"]
    pts = make_points(g, base={"spread": 0.1})
    assert len(pts) == 12 and all(p.spread == 0.1 for p in pts)
    assert len({(p.rho_ratio, p.q_scale, p.path) for p in pts}) == 12
    rng = parse_ranges(["spread=0:0.4", "delay=0:6"])
    a = make_points(None, rng, samples=8, seed=3)
    b = make_points(None, rng, samples=8, seed=3)
    c = make_points(None, rng, samples=8, seed=4)
    assert a == b and a != c
    sp = sorted(p.spread for p in a)
    assert all(0 <= v <= 0.4 for v in sp)
    # Latin hypercube: one sample in each of the 8 strata of every axis
    assert sorted(int(v / 0.05) for v in sp) == list(range(8))
    assert all(isinstance(p.delay, int) for p in a)


@pytest.mark.parametrize(
    "args, match",
    [
        (dict(texts=["rho=1,2"]), "unknown sweep key 'rho'; did you mean 'rho_ratio'"),
        (dict(texts=["q_scale="]), "empty list"),
        (dict(texts=["q_scale=1,a"]), "not a number"),
        (dict(texts=["q_scale"]), "KEY=v1"),
    ],
)
def test_bad_grid_names_the_field(args, match):
    with pytest.raises(ConfigError, match=match):
        parse_grid(args["texts"], "grid")


def test_bad_points_and_ranges():
    with pytest.raises(ConfigError, match="lo < hi"):
        parse_ranges(["spread=0.5:0.1"])
    with pytest.raises(ConfigError, match="takes names"):
        parse_ranges(["path=0:1"])
    with pytest.raises(ConfigError, match="samples"):
        make_points(None, {"spread": (0.0, 0.3)}, samples=0)
    with pytest.raises(ConfigError, match="rho_ratio"):
        Point(rho_ratio=1.0)
    with pytest.raises(ConfigError, match="delay"):
        Point(delay=1.5)
    with pytest.raises(ConfigError, match="spread"):
        Point(spread=1.2)


def test_chunk_depends_only_on_robot_seeds():
    pt = Point(spread=0.3, path="path2")
    whole = run_chunk(Chunk(0, pt, 0, 4, 5, 1e-3, DUR))
    parts = [run_chunk(Chunk(0, pt, lo, lo + 2, 5, 1e-3, DUR)) for lo in (2, 0)]
    joined = {k: parts[1][k] + parts[0][k] for k in whole}
    assert _strip(joined) == _strip(whole)  # bit for bit (float equality of every entry)
    other = run_chunk(Chunk(0, pt, 0, 2, 6, 1e-3, DUR))  # another study seed
    assert other["M"] != whole["M"][:2]
    assert all(d == -1 for d in whole["diverged_at"])
    assert all(np.isfinite(whole["energy"])) and min(whole["peak_torque"]) > 0


def test_batch_and_loop_engines_agree_without_delay():
    c = Chunk(0, Point(spread=0.2, q_scale=2.0, theta=0.001), 3, 5, 1, 1e-3, DUR)
    assert _strip(run_chunk(c, engine="loop")) == _strip(run_chunk(c))


def test_delay_changes_the_result_and_is_recorded():
    a = run_chunk(Chunk(0, Point(delay=0), 0, 1, 0, 1e-3, DUR))
    b = run_chunk(Chunk(0, Point(delay=5), 0, 1, 0, 1e-3, DUR))
    assert b["delay"] == [5] and a["M"] == b["M"]  # same robot
    assert a["rmse_x1"] != b["rmse_x1"]


def test_sweep_dataset_resume_and_settings(tmp_path):
    pd = pytest.importorskip("pandas")
    from omnihinf.experiments.sweep import part_name, read_dataset, run_sweep

    pts = make_points(parse_grid(["q_scale=0.5,1", "path=path1,path4"]))
    out = tmp_path / "s"
    seen = []
    summ = run_sweep(pts, out, robots=3, chunk=2, duration=DUR, progress=seen.append)
    df = read_dataset(out)
    assert len(df) == 12 and seen[-1]["chunks_done"] == seen[-1]["chunks_total"] == 8
    assert set(df["point"]) == {0, 1, 2, 3}
    assert list(summ["robots"]) == [3, 3, 3, 3]
    assert (out / "summary.csv").exists() and (out / "fig_pareto.png").exists()
    # resume: remove two chunk files, rerun: only those run, same numbers
    chunks = chunks_of(pts, 3, 2, 0, 1e-3, DUR)
    kept = {c: (out / "dataset" / part_name(c)).read_bytes() for c in chunks[2:]}
    for c in chunks[:2]:
        (out / "dataset" / part_name(c)).unlink()
    run_sweep(pts, out, robots=3, chunk=2, duration=DUR, report=False)
    last = json.loads((out / "settings.json").read_text())["last_run"]
    assert last["chunks_run"] == 2
    for c, blob in kept.items():
        assert (out / "dataset" / part_name(c)).read_bytes() == blob
    pd.testing.assert_frame_equal(
        read_dataset(out).drop(columns="wall_s"), df.drop(columns="wall_s")
    )
    with pytest.raises(ConfigError, match="^out: .*other settings"):
        run_sweep(pts, out, robots=4, chunk=2, duration=DUR)
    assert not list(out.rglob("*.tmp"))


def test_report_front_and_frontier():
    import pandas as pd

    from omnihinf.experiments.sweep_summary import feasible_frontier, pareto_front

    e = np.array([1.0, 2.0, 3.0, 2.5, 1.5])
    p = np.array([5.0, 2.0, 1.0, 3.0, 6.0])
    assert list(pareto_front(e, p)) == [0, 1, 2]
    rows = []
    for sp in (0.0, 0.2, 0.4):
        for d in (0, 2):
            for path in ("path1", "path2"):
                bad = (sp >= 0.4) or (d == 2 and sp >= 0.2 and path == "path2")
                rows.append(
                    {
                        "spread": sp,
                        "delay": d,
                        "path": path,
                        "robots": 5,
                        "diverged": 0,
                        "divergence_rate": 0.0,
                        "rmse_pos_p90": 2e-3 if bad else 5e-4,
                        "rmse_pos_max": 0,
                        "rmse_pos_median": 0,
                        "energy_median": 0,
                    }
                )
    fr = feasible_frontier(pd.DataFrame(rows), "spread", "delay", tol=1e-3)
    assert fr == {0: 0.2, 2: 0.0}


def test_robot_toml_axis_sets_the_nominal_robot(tmp_path):
    from omnihinf.model.params import RobotParams

    heavy = tmp_path / "heavy.toml"
    heavy.write_text(f"M = {RobotParams().M * 1.5}\n")
    a = run_chunk(Chunk(0, Point(spread=0.0), 0, 1, 0, 1e-3, DUR))
    b = run_chunk(Chunk(0, Point(spread=0.0, robot=str(heavy)), 0, 1, 0, 1e-3, DUR))
    assert b["M"][0] == pytest.approx(1.5 * a["M"][0]) and b["robot"] == [str(heavy)]
    assert b["rmse_x1"] != a["rmse_x1"]
    pts = make_points(parse_grid([f"robot={heavy},{tmp_path / 'missing.toml'}"]))
    from omnihinf.experiments.sweep import check_sweep

    with pytest.raises(ConfigError, match="missing.toml"):
        check_sweep(pts, tmp_path / "o", 1, 1, 0, 1e-3, DUR, "hinf")
