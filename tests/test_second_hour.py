"""A new user's second hour: files other tools read with their defaults, messages that
point at the real mistake (a key named by its meaning, a robot in grams), the exit code
of a missing extra, the help texts."""

from __future__ import annotations

import importlib.util
import os
import stat
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf.cli import main
from omnihinf.errors import ConfigError
from omnihinf.model.params import PRESETS, RobotParams, plausibility
from omnihinf.sim.references import BUILTIN

ROOT = Path(__file__).resolve().parents[1]


def _has(mod: str) -> bool:
    return importlib.util.find_spec(mod) is not None


def _ok(r) -> None:
    assert r.exit_code == 0, (r.output, r.exception)


# --------------------------------------------------------------------- readable files
def _commands(tmp: Path) -> list[list[str]]:
    """Short runs of every command that writes a CSV (those whose extra is installed)."""
    cmds = [
        ["simulate", "--path", "path1", "--duration", "0.05", "--out", str(tmp / "sim")],
        ["reproduce", "--duration", "0.02", "--no-plots", "--jobs", "1", "--out", str(tmp / "rep")],
        ["montecarlo", "--robots", "3", "--duration", "0.05", "--out", str(tmp / "mc")],
        [
            "compare",
            "--controllers",
            "hinf,lqr",
            "--scenarios",
            "nominal",
            "--paths",
            "path1",
            "--duration",
            "0.1",
            "--out",
            str(tmp / "cmp"),
        ],
    ]
    if _has("pyarrow") and _has("pandas"):
        cmds.append(
            ["sweep", "--grid", "theta=0.001,0.002", "--robots", "2", "--chunk", "1"]
            + ["--duration", "0.05", "--no-plots", "--out", str(tmp / "sw")]
        )
    if _has("toppra"):
        cmds.append(
            ["plan", "--waypoints", str(ROOT / "examples" / "route10.csv")]
            + ["--out", str(tmp / "plan" / "route.csv")]
        )
    return cmds


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """The output folder of one short run of each command, under a 0o022 umask."""
    tmp = tmp_path_factory.mktemp("out")
    old = os.umask(0o022)
    try:
        for args in _commands(tmp):
            _ok(CliRunner().invoke(main, args))
    finally:
        os.umask(old)
    return tmp


#: Columns that hold labels, not numbers.
LABELS = {"path", "source", "dBw", "controller", "scenario", "status", "note", "robot_file"}


def test_every_csv_the_commands_write_reads_with_pandas_defaults(written):
    """``pandas.read_csv(f)`` with no options: the header is the first line (no comment
    above it), every column but the labels is numeric, and no column is unnamed."""
    pd = pytest.importorskip("pandas")
    files = sorted(written.rglob("*.csv"))
    names = {f.name for f in files}
    assert {"trajectory.csv", "table1.csv", "robots.csv", "comparison.csv"} <= names
    for f in files:
        df = pd.read_csv(f)
        assert len(df) > 0, f
        assert not any(str(c).startswith(("#", "Unnamed")) for c in df.columns), (f, df.columns)
        for c in df.columns:
            if c in LABELS or df[c].isna().all():
                continue
            if df[c].dtype == bool:
                continue
            assert pd.api.types.is_numeric_dtype(df[c]), (f.name, c, df[c].head(3).tolist())
    if _has("toppra"):
        plan = pd.read_csv(written / "plan" / "route.csv")
        assert list(plan.columns) == ["t", "x", "y", "theta"]
        assert plan["t"].iloc[0] == 0.0 and plan["t"].is_monotonic_increasing


def test_every_csv_reads_with_numpy_and_polars(written):
    """``numpy.genfromtxt(..., names=True)`` finds the header and numbers under it;
    polars (when installed) reads the same columns as pandas."""
    for f in sorted(written.rglob("*.csv")):
        a = np.genfromtxt(f, delimiter=",", names=True, dtype=None, encoding="utf-8")
        assert a.dtype.names is not None and a.size > 0, f
        head = f.read_text().splitlines()[0].split(",")
        assert len(a.dtype.names) == len(head), f
    if _has("polars"):
        import polars as pl

        for f in sorted(written.rglob("*.csv")):
            assert pl.read_csv(f).columns == f.read_text().splitlines()[0].split(","), f


def test_plan_provenance_is_in_its_sidecar(written):
    if not _has("toppra"):
        pytest.skip("optional dependency 'toppra' not installed (pip install 'omnihinf[plan]')")
    import json

    side = json.loads((written / "plan" / "route.plan.json").read_text())
    assert side["waypoints"] == 10 and side["duration"] > 0
    assert (written / "plan" / "route.csv").read_text().startswith("t,x,y,theta\n")


def test_sweep_parquet_parts_have_the_umask_mode(written):
    """docs/runs.md: every file (Parquet parts too) gets ``0666 & ~umask``."""
    if not _has("pyarrow"):
        pytest.skip("optional dependency 'pyarrow' not installed (pip install 'omnihinf[dist]')")
    parts = sorted((written / "sw" / "dataset").glob("part-*.parquet"))
    assert len(parts) == 4  # 2 points x 2 chunks of one robot
    for f in parts + sorted(written.rglob("*.csv")) + sorted(written.rglob("*.json")):
        assert stat.S_IMODE(f.stat().st_mode) == 0o644, f


# ------------------------------------------------------------------------- messages
@pytest.mark.parametrize(
    "key, want",
    [
        ("mass", "M"),
        ("robot_mass_kg", "M"),
        ("inertia", "J"),
        ("moment_of_inertia", "J"),
        ("wheel_radius", "r"),
        ("wheelRadius", "r"),
        ("gear", "I"),
        ("gear_ratio", "I"),
        ("torque_limit", "u_max"),
        ("Bnv", "Bvn"),  # spelling still works where the name is a symbol
        ("bw", "Bw"),
    ],
)
def test_unknown_key_suggests_the_parameter_it_means(tmp_path, key, want):
    f = tmp_path / "robot.toml"
    f.write_text(f"{key} = 1.0\n")
    with pytest.raises(ConfigError, match=f"unknown parameter '{key}'; did you mean '{want}'"):
        RobotParams.from_toml(f)


def test_presets_and_examples_are_plausible():
    for name, p in PRESETS.items():
        assert plausibility(p) == [], name


@pytest.mark.parametrize(
    "change, says",
    [
        ({"M": 14000.0}, r"params\.M = 14000 kg .*grams\? \(use M = 14 kg\)"),
        ({"r": 50.0, "d": 200.0}, r"params\.r = 50 m .*millimetres\? \(use r = 0\.05 m\)"),
        ({"d": 20.0}, r"params\.d = 20 m .*centimetres\? \(use d = 0\.2 m\)"),
        ({"J": 3500.0}, r"params\.J = 3500 kg m\^2 does not fit .*kg cm\^2"),
        ({"I": 0.05}, r"params\.I = 0\.05 .*motor : wheel\? .*I = 20"),
        ({"r": 0.3}, r"params\.r = 0\.3 m \(wheel radius\) is not smaller than params\.d"),
        ({"u_max": 150.0}, r"params\.u_max = 150 N m .*use u_max = 0\.15 N m"),
    ],
)
def test_plausibility_names_the_field_and_the_likely_unit(change, says):
    issues = plausibility(RobotParams().replace(**change))
    assert issues and __import__("re").search(says, issues[0]), issues


def test_a_robot_in_grams_is_blamed_before_the_reference(tmp_path):
    """``M = 14000`` (grams) makes every reference look too fast for the robot; the
    message names the mass and the unit, not the path."""
    from omnihinf.sim.refcheck import ImplausibleRobotError, check_reference

    with pytest.raises(ImplausibleRobotError, match=r"^params\.M = 14000 kg .*grams"):
        check_reference(BUILTIN["path1"], RobotParams(M=14000.0))
    check_reference(BUILTIN["path1"], RobotParams())  # the default robot passes
    f = tmp_path / "grams.toml"
    f.write_text("M = 14000\n")
    r = CliRunner().invoke(main, ["simulate", "--path", "path1", "--params", str(f)])
    assert r.exit_code == 2, r.output
    line = r.output.strip().splitlines()[-1]
    assert line.startswith("error: --params: params.M = 14000 kg") and "grams" in line
    assert "faster than this robot" not in line


def test_sweep_workers_without_dask_exits_4(tmp_path):
    """A missing extra is exit 4 (DependencyNotInstalled) for sweep as for plan."""
    with mock.patch("omnihinf.runtime.dist.have_dask", lambda: False):
        r = CliRunner().invoke(
            main,
            ["sweep", "--grid", "theta=0.001", "--robots", "2", "--workers", "2"]
            + ["--out", str(tmp_path / "sw")],
        )
    assert r.exit_code == 4, r.output
    assert "pip install 'omnihinf[dist]'" in r.output and "--workers" in r.output


def test_reproduce_help_lists_duration():
    r = CliRunner().invoke(main, ["reproduce", "--help"])
    _ok(r)
    assert "--duration" in r.output and "--jobs" in r.output


# --------------------------------------------------------------------------- sensor
@pytest.mark.parametrize("pos_std, heading_std", [(2e-3, 2e-3), (5e-3, 1e-3)])
def test_sensor_noise_has_the_stated_level(pos_std, heading_std):
    """The sensor's noise, measured directly: zero mean, the stated std on x and y
    (position) and on the heading, independent axes; 40 000 draws bound the sample std
    to about 1 % (tolerance 3 %)."""
    from omnihinf.estimation.tuning import DEFAULT_NOISE
    from omnihinf.sim.sensors import Sensor

    assert DEFAULT_NOISE == (2e-3, 2e-3)
    s = Sensor(pos_std, heading_std, seed=7)
    x = np.array([1.0, 0.3, -2.0, 0.1, 0.4, 0.0])
    v = np.array([s.measure(x) for _ in range(40_000)]) - x[[0, 2, 4]]
    std = v.std(axis=0)
    np.testing.assert_allclose(std, [pos_std, pos_std, heading_std], rtol=0.03)
    assert np.all(np.abs(v.mean(axis=0)) < 4 * std / np.sqrt(len(v)))
    assert abs(np.corrcoef(v.T)[0, 1]) < 0.03
    np.testing.assert_allclose(s.R, np.diag([pos_std**2, pos_std**2, heading_std**2]))


# ------------------------------------------------------------------ example robots
EXAMPLE_ROBOTS = {"small": "light", "medium": "default", "heavy": "heavy"}


@pytest.mark.parametrize("name", list(EXAMPLE_ROBOTS))
def test_example_robot_files_load_explain_every_key_and_simulate(name, tmp_path):
    """``examples/robots/<name>.toml``: the preset's values, a comment with the unit
    above every key, plausible, and ``simulate --params`` runs it."""
    f = ROOT / "examples" / "robots" / f"{name}.toml"
    p = RobotParams.from_toml(f)
    assert p == PRESETS[EXAMPLE_ROBOTS[name]]
    assert plausibility(p) == []
    lines = f.read_text().splitlines()
    keys = [i for i, ln in enumerate(lines) if "=" in ln and not ln.startswith("#")]
    assert {lines[i].split("=")[0].strip() for i in keys} == set(p.as_dict())
    units = ("kg", "m", "N", "dimensionless", "rad")
    for i in keys:
        assert lines[i - 1].startswith("#"), f"no comment above {lines[i]!r}"
        comment = " ".join(ln for ln in lines[max(0, i - 2) : i] if ln.startswith("#"))
        assert any(u in comment for u in units), (lines[i], comment)
    r = CliRunner().invoke(
        main, ["simulate", "--path", "path1", "--duration", "0.1", "--params", str(f)]
    )
    _ok(r)


# ----------------------------------------------------------------- cold-start check
def test_cold_start_check_fails_beyond_twice_the_stored_figure():
    """``benchmarks/cold_start.py --check`` (CI): a first reproduce more than 2x the
    stored figure is reported, within 2x it is not; the stored run has the figures."""
    import json

    spec = importlib.util.spec_from_file_location("cold_start", ROOT / "benchmarks/cold_start.py")
    cs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs)
    stored = json.loads((ROOT / "benchmarks" / "runs" / "cold_start.json").read_text())
    assert all(stored[k] > 0 for k in cs.CHECKED)
    ok = {k: 1.9 * stored[k] for k in cs.CHECKED}
    assert cs.check(ok, stored) == []
    slow = {**ok, "first_reproduce_s": 2.1 * stored["first_reproduce_s"]}
    (msg,) = cs.check(slow, stored)
    assert msg.startswith("first_reproduce_s:") and "2x the stored" in msg
    assert cs.machine()["cpus"] == os.cpu_count()


# ------------------------------------------------------------------- sweep report
def _fake_summary():
    pd = pytest.importorskip("pandas")
    from omnihinf.experiments.points import DEFAULTS
    from omnihinf.experiments.sweep_summary import SUMMARY

    rng = np.random.default_rng(3)
    rows = []
    for i, (q, r) in enumerate((q, r) for q in (0.25, 0.5, 1, 2, 4, 8) for r in (0.5, 1, 2)):
        row = {"point": i, **DEFAULTS, "q_scale": q, "r": r}
        row.update(dict.fromkeys(SUMMARY, 0.0))
        row.update(
            robots=4,
            energy_median=1.234567e-5 * q / r + rng.uniform(0, 1e-6),
            rmse_pos_p90=4e-4 / np.sqrt(q) * r**0.3,
        )
        rows.append(row)
    return pd.DataFrame(rows)


def test_pareto_x_tick_labels_do_not_run_together():
    """The tick labels of the energy axis are short and do not overlap (the power of ten
    is in the axis label)."""
    import matplotlib.pyplot as plt

    from omnihinf.experiments.sweep_summary import pareto_figure

    fig = pareto_figure(_fake_summary())
    fig.canvas.draw()
    ax = fig.axes[0]
    ticks = [t for t in ax.get_xticklabels() if t.get_text()]
    assert 3 <= len(ticks) <= 7
    assert all(len(t.get_text()) <= 6 for t in ticks), [t.get_text() for t in ticks]
    boxes = sorted((t.get_window_extent() for t in ticks), key=lambda b: b.x0)
    assert all(a.x1 < b.x0 for a, b in zip(boxes, boxes[1:]))
    assert "1e-5 N^2 m^2 s" in ax.get_xlabel() or "1e-4 N^2 m^2 s" in ax.get_xlabel()
    assert not ax.xaxis.get_offset_text().get_text()
    plt.close(fig)


def test_report_on_a_sweep_folder(tmp_path):
    """``omnihinf report SWEEP``: the summary table (one row per point), the Pareto front
    and the robustness map, interactive (plotly)."""
    pytest.importorskip("plotly")
    if not _has("pyarrow"):
        pytest.skip("optional dependency 'pyarrow' not installed (pip install 'omnihinf[dist]')")
    out = tmp_path / "sw"
    args = ["sweep", "--grid", "q_scale=0.5,1", "--grid", "r=0.5,1", "--robots", "2"]
    _ok(CliRunner().invoke(main, args + ["--duration", "0.05", "--no-plots", "--out", str(out)]))
    r = CliRunner().invoke(main, ["report", str(out)])
    _ok(r)
    page = (out / "report.html").read_text()
    assert "omnihinf sweep: sw" in page and "Accuracy-energy Pareto front" in page
    assert "Robustness map over q_scale and r" in page and '"type":"heatmap"' in page
    assert page.count('class="sortable"') == 1 and "rmse_pos_p90 (m)" in page
    body = page.split('class="sortable"')[1].split("</table>")[0]
    assert body.count("<tr>") == 1 + 4  # header + one row per point
