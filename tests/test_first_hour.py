"""A new user's first hour: stale-result reuse, reference plausibility, file modes,
option names, metrics.json contents, suggestions, the Python API, compact trajectories,
the MuJoCo plant in the studies, help texts."""

from __future__ import annotations

import json
import os
import stat
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf import provenance
from omnihinf.cli import main
from omnihinf.errors import ConfigError
from omnihinf.sim.references import BUILTIN

DUR = "0.05"


@pytest.fixture
def runner():
    return CliRunner()


def _lines(text):
    return [ln for ln in text.splitlines() if ln.strip()]


@pytest.fixture
def other_code(monkeypatch):
    """Pretend the package's code changed (another code hash)."""

    def change():
        monkeypatch.setattr(provenance, "code_hash", lambda: "0123456789abcdef")

    return change


def _write_csv(path, t, x, y, th):
    rows = "\n".join(",".join(repr(float(v)) for v in row) for row in zip(t, x, y, th))
    path.write_text("t,x,y,theta\n" + rows + "\n")
    return path


@pytest.fixture
def degrees_csv(tmp_path):
    """path4 (one heading turn per lap) with the heading written in degrees, wrapped at
    +-180, as a user's logger would."""
    t = np.arange(0.0, 10.0, 0.05)
    x, _ = BUILTIN["path4"].sample(t)
    th = (np.degrees(x[:, 4]) + 180.0) % 360.0 - 180.0
    return _write_csv(tmp_path / "deg.csv", t, x[:, 0], x[:, 2], th)


# ----------------------------------------------------------------- provenance / reuse
def test_code_hash_is_stable_and_keys_depend_on_settings_and_code(other_code):
    h = provenance.code_hash()
    assert len(h) == 16 and h == provenance.code_hash()
    k1, k2 = provenance.result_key({"a": 1}), provenance.result_key({"a": 2})
    assert k1 != k2 and k1 == provenance.result_key({"a": 1})
    other_code()
    assert provenance.result_key({"a": 1}) != k1


def test_reproduce_reuses_only_cases_of_the_same_code(tmp_path, other_code):
    from omnihinf.experiments.reproduce import reproduce

    seen = []
    kw = dict(
        duration=0.05,
        plots=False,
        jobs=1,
        only=["path1", "setpoint1"],
        on_start=lambda reused, total, jobs: seen.append((reused, total)),
    )
    first = reproduce(tmp_path, **kw)
    reproduce(tmp_path, **kw)
    assert seen == [(0, 2), (2, 2)]
    reproduce(tmp_path, fresh=True, **kw)
    assert seen[-1] == (0, 2)
    other_code()
    again = reproduce(tmp_path, **kw)
    assert seen[-1] == (0, 2)  # computed by other code: recomputed, not reused
    assert again["path1"]["rmse"] == first["path1"]["rmse"]
    assert again["path1"]["reuse_key"] != first["path1"]["reuse_key"]


def test_reproduce_cli_says_what_it_reused(runner, tmp_path):
    args = ["reproduce", "--out", str(tmp_path), "--duration", "0.02", "--no-plots", "--jobs", "1"]
    r1 = runner.invoke(main, args)
    assert r1.exit_code == 0, r1.output
    assert "running 18 cases on 1 worker" in r1.output
    assert "tables in" in r1.output and "figures" not in r1.output.split("tables in")[1]
    r2 = runner.invoke(main, args)
    assert r2.exit_code == 0, r2.output
    assert f"reused 18 of 18 cases from {tmp_path}/ (use --fresh to recompute)" in r2.output
    assert "running" not in r2.output
    r3 = runner.invoke(main, args + ["--fresh"])
    assert "reused" not in r3.output and "running 18 cases" in r3.output


def test_compare_reuse_and_fresh(tmp_path, other_code):
    from omnihinf.experiments.compare import CompareSettings, run_compare

    seen = []
    s = CompareSettings(duration=0.1)

    def go(**kw):
        return run_compare(
            tmp_path,
            ["hinf"],
            ["nominal"],
            ["path1"],
            s,
            on_start=lambda reused, total: seen.append((reused, total)),
            **kw,
        )

    rows = go()
    go()
    go(fresh=True)
    other_code()
    go()
    assert seen == [(0, 1), (1, 1), (0, 1), (0, 1)]
    assert "plant: rigid" in (tmp_path / "comparison.md").read_text()
    assert rows[0]["status"] == "ok"


def test_montecarlo_reuse_and_stale_chunks(tmp_path, other_code):
    from omnihinf.experiments.montecarlo import monte_carlo

    seen = []
    kw = dict(
        robots=2,
        chunk=1,
        duration=0.05,
        estimator="none",
        out=tmp_path,
        on_start=lambda reused, total: seen.append((reused, total)),
    )
    a = monte_carlo(**kw)
    monte_carlo(**kw)
    monte_carlo(fresh=True, **kw)
    other_code()
    b = monte_carlo(**kw)
    assert seen == [(0, 2), (2, 2), (0, 2), (0, 2)]
    assert b["robots_run_in_last_run"] == 2
    assert a["rmse_position_m"] == b["rmse_position_m"]


# ----------------------------------------------------------------- references
def test_builtin_references_are_plausible_for_every_preset():
    from omnihinf.model.params import PRESETS
    from omnihinf.sim.refcheck import check_reference

    for p in PRESETS.values():
        for ref in BUILTIN.values():
            check_reference(ref, p)


def test_degrees_heading_refused_with_row_and_cause(runner, degrees_csv):
    r = runner.invoke(main, ["simulate", "--path", str(degrees_csv), "--duration", DUR])
    assert r.exit_code == 2, r.output
    (line,) = _lines(r.output)
    assert line.startswith("error: --path:") and "row " in line and "degrees?" in line
    assert "--no-reference-check" in line


def test_radians_version_of_the_same_path_runs(runner, tmp_path):
    t = np.arange(0.0, 10.0, 0.05)
    x, _ = BUILTIN["path4"].sample(t)
    f = _write_csv(tmp_path / "rad.csv", t, x[:, 0], x[:, 2], np.angle(np.exp(1j * x[:, 4])))
    r = runner.invoke(main, ["simulate", "--path", str(f), "--duration", DUR])
    assert r.exit_code == 0, r.output


def test_slow_degrees_heading_and_mm_positions_refused(tmp_path):
    from omnihinf.sim.refcheck import ReferenceError, check_reference
    from omnihinf.sim.references import get_reference

    t = np.arange(0.0, 10.0, 0.05)
    x, _ = BUILTIN["path1"].sample(t)  # heading sways +-0.5 rad: no wrap in degrees
    deg = _write_csv(tmp_path / "sway.csv", t, x[:, 0], x[:, 2], np.degrees(x[:, 4]))
    with pytest.raises(ReferenceError, match=r"row \d+ .*degrees\?"):
        check_reference(get_reference(str(deg)))
    mm = _write_csv(tmp_path / "mm.csv", t, 1e3 * x[:, 0], 1e3 * x[:, 2], x[:, 4])
    with pytest.raises(ReferenceError, match="mm or cm"):
        check_reference(get_reference(str(mm)))


def test_reference_check_overridable(runner, degrees_csv):
    r = runner.invoke(
        main, ["simulate", "--path", str(degrees_csv), "--duration", DUR, "--no-reference-check"]
    )
    assert r.exit_code == 0, r.output
    from omnihinf.sim.refcheck import ReferenceBounds

    b = ReferenceBounds.parse("10,,,", None)
    assert b.speed == 10.0 and b.yaw_rate == ReferenceBounds.for_robot().yaw_rate
    with pytest.raises(ConfigError, match="four values"):
        ReferenceBounds.parse("1,2", None)
    bad = runner.invoke(main, ["simulate", "--path", "path1", "--reference-limits", "x,,,"])
    assert bad.exit_code == 2 and "--reference-limits" in bad.output


def test_moving_start_warns_with_peak_torque(runner, tmp_path):
    t = np.arange(0.0, 3.0, 0.05)
    f = _write_csv(tmp_path / "move.csv", t, 0.5 * t, 0 * t, 0 * t)
    r = runner.invoke(main, ["simulate", "--path", str(f), "--duration", "1.5"])
    assert r.exit_code == 0, r.output
    warn = [ln for ln in r.output.splitlines() if ln.startswith("warning:")]
    assert len(warn) == 1 and "does not start at rest" in warn[0]
    assert "peak torque" in warn[0] and "% of u_max" in warn[0]
    quiet = runner.invoke(main, ["simulate", "--path", "path1", "--duration", DUR])
    assert "warning:" not in quiet.output


# ----------------------------------------------------------------- file modes
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_atomic_writes_follow_the_umask(tmp_path, umask, mode):
    from omnihinf.io import atomic_write_json, atomic_write_text

    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        atomic_write_json(tmp_path / "b.json", {"a": 1})
    finally:
        os.umask(old)
    for name in ("a.txt", "b.json"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode


# ----------------------------------------------------------------- names, metrics.json
def test_new_option_names_and_deprecated_aliases(runner, tmp_path):
    help_text = runner.invoke(main, ["simulate", "--help"]).output
    for opt in ("--r-weight", "--controller-clip", "--limit-mode", "--every"):
        assert opt in help_text
    for old in ("--r ", "--saturate ", "--saturation "):
        assert old not in help_text
    new = runner.invoke(
        main,
        [
            "simulate",
            "--path",
            "path1",
            "--duration",
            DUR,
            "--r-weight",
            "2",
            "--controller-clip",
            "--out",
            str(tmp_path / "new"),
        ],
    )
    old = runner.invoke(
        main,
        [
            "simulate",
            "--path",
            "path1",
            "--duration",
            DUR,
            "--r",
            "2",
            "--saturate",
            "--saturation",
            "clip",
            "--out",
            str(tmp_path / "old"),
        ],
    )
    assert new.exit_code == 0 and old.exit_code == 0, old.output
    assert "warning:" not in new.output
    for o in ("--r ", "--saturate ", "--saturation "):
        assert f"warning: {o}is deprecated" in old.output
    a = json.loads((tmp_path / "new" / "metrics.json").read_text())
    b = json.loads((tmp_path / "old" / "metrics.json").read_text())
    assert a["rmse"] == b["rmse"] and a["tuning"]["r_weight"] == 2.0


def test_metrics_json_records_the_run(runner, tmp_path):
    from omnihinf.model.params import RobotParams

    toml = tmp_path / "robot.toml"
    toml.write_text("M = 12.0\nr = 0.06\n")
    r = runner.invoke(
        main,
        [
            "simulate",
            "--path",
            "path1",
            "--duration",
            DUR,
            "--params",
            str(toml),
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["robot"] == RobotParams(M=12.0, r=0.06).as_dict()
    t = m["tuning"]
    assert np.shape(t["Q"]) == (6, 6) and t["r_weight"] > 0 and t["rho"] > t["rho_min"] > 0
    assert m["omnihinf_version"] == provenance.package_version()
    assert m["code_hash"] == provenance.code_hash()
    assert "simulate --path path1" in m["command_line"]
    assert "estimation_rmse" not in m and "r" not in m
    r = runner.invoke(
        main,
        [
            "simulate",
            "--path",
            "path1",
            "--duration",
            DUR,
            "--estimator",
            "hinf",
            "--out",
            str(tmp_path / "e"),
        ],
    )
    assert "estimation_rmse" in json.loads((tmp_path / "e" / "metrics.json").read_text())


# ----------------------------------------------------------------- suggestions
def test_option_typo_gets_did_you_mean_on_one_line(runner):
    r = runner.invoke(main, ["simulate", "--path", "path1", "--estimater", "hinf"])
    assert r.exit_code == 2
    (line,) = _lines(r.output)
    assert line.startswith("error: No such option '--estimater'")
    assert "Did you mean" in line and "'--estimator'" in line
    assert "--saturate" not in line  # hidden aliases are not suggested


@pytest.mark.parametrize(
    "typo, meant", [("Bnv", "Bvn"), ("Cnv", "Cvn"), ("bw", "Bw"), ("Bvv", "Bv"), ("umax", "u_max")]
)
def test_toml_key_suggestions_find_transpositions(tmp_path, typo, meant):
    from omnihinf.model.params import RobotParams

    f = tmp_path / "robot.toml"
    f.write_text(f"{typo} = 1.0\n")
    with pytest.raises(ConfigError, match=f"did you mean '{meant}'"):
        RobotParams.from_toml(f)


def test_controller_table_key_suggestion(tmp_path):
    from omnihinf.control.tuning import controller_table

    f = tmp_path / "robot.toml"
    f.write_text("[controller]\nohr = 1.0\n")
    with pytest.raises(ConfigError, match="did you mean 'rho'"):
        controller_table(f)


# ----------------------------------------------------------------- Python API
def test_runconfig_accepts_a_toml_path(tmp_path):
    from omnihinf.model.params import RobotParams
    from omnihinf.sim.experiment import RunConfig

    f = tmp_path / "robot.toml"
    f.write_text("M = 11.0\n")
    assert RunConfig(params=str(f)).params == RobotParams(M=11.0)
    assert RunConfig(params=f, plant_params=f).plant_params == RobotParams(M=11.0)
    with pytest.raises(ConfigError, match="file not found"):
        RunConfig(params=str(tmp_path / "missing.toml"))
    with pytest.raises(ConfigError, match="params: expected RobotParams"):
        RunConfig(params=3.0)


def test_one_model_serves_controller_and_plant():
    from omnihinf import simulate
    from omnihinf.control import HInfController
    from omnihinf.model.equations import OmniModel
    from omnihinf.sim.plants import AnalyticPlant

    ref = BUILTIN["path2"]
    shared = OmniModel()
    a = simulate(ref, HInfController(shared), AnalyticPlant(shared), duration=0.2)
    b = simulate(ref, HInfController(OmniModel()), AnalyticPlant(OmniModel()), duration=0.2)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)


@pytest.mark.mujoco
def test_mujoco_plant_takes_the_model():
    from omnihinf.model.equations import OmniModel
    from omnihinf.model.params import RobotParams
    from omnihinf.mujoco.plant import MujocoPlant

    p = RobotParams(M=12.0)
    assert MujocoPlant(OmniModel(p)).params == p
    with pytest.raises(ConfigError, match="params: expected"):
        MujocoPlant("robot")


# ----------------------------------------------------------------- trajectory output
@pytest.fixture(scope="module")
def short_run():
    from omnihinf.sim.experiment import RunConfig, run

    return run(RunConfig(path="path3", duration=0.5))


def test_compact_trajectory_round_trips(short_run, tmp_path):
    from omnihinf.sim.metrics import rmse
    from omnihinf.sim.trajio import trajectory_csv, write_trajectory

    f = write_trajectory(short_run, tmp_path / "trajectory.csv")
    assert f.read_text() == trajectory_csv(short_run)
    head = f.read_text().splitlines()[0]
    assert head == ",".join(short_run.HEADER)
    back = np.loadtxt(f, delimiter=",", skiprows=1)
    tab = short_run.table()
    assert back.shape == tab.shape
    assert np.all(np.abs(back - tab) <= 5e-9 * np.abs(tab) + 1e-300)
    r0 = rmse(short_run.x, short_run.x_ref)
    r1 = rmse(back[:, 1:7], back[:, 7:13])
    assert np.allclose(r1, r0, rtol=1e-4, atol=1e-12)
    full = "\n".join(",".join(f"{v:.17g}" for v in row) for row in tab)
    assert len(f.read_text()) < 0.75 * len(full)


def test_to_csv_is_the_compact_format(short_run, tmp_path):
    from omnihinf.sim.trajio import trajectory_csv

    short_run.to_csv(tmp_path / "t.csv")
    assert (tmp_path / "t.csv").read_text() == trajectory_csv(short_run)


def test_every_n_decimates(short_run, tmp_path, runner):
    from omnihinf.sim.trajio import write_trajectory

    f = write_trajectory(short_run, tmp_path / "t.csv", every=10)
    back = np.loadtxt(f, delimiter=",", skiprows=1)
    assert np.allclose(back[:, 0], short_run.t[::10])
    with pytest.raises(ConfigError, match="every"):
        write_trajectory(short_run, tmp_path / "t.csv", every=0)
    r = runner.invoke(
        main,
        [
            "simulate",
            "--path",
            "path1",
            "--duration",
            DUR,
            "--every",
            "5",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert r.exit_code == 0, r.output
    rows = (tmp_path / "o" / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 10  # 50 steps, every 5th
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["trajectory_every"] == 5


def test_parquet_without_pyarrow_is_a_clear_error(short_run, tmp_path, monkeypatch, runner):
    from omnihinf.sim.trajio import DependencyNotInstalled, write_trajectory

    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(DependencyNotInstalled, match=r"pip install 'omnihinf\[dist\]'"):
        write_trajectory(short_run, tmp_path / "t.parquet")
    r = runner.invoke(
        main,
        [
            "simulate",
            "--path",
            "path1",
            "--duration",
            DUR,
            "--trajectory-format",
            "parquet",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert r.exit_code == 4 and "pyarrow" in r.output and "Traceback" not in r.output


def test_parquet_round_trip(short_run, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    from omnihinf.sim.trajio import write_trajectory

    f = write_trajectory(short_run, tmp_path / "t.parquet")
    tab = pq.read_table(f)
    assert tab.column_names == list(short_run.HEADER)
    assert np.array_equal(
        np.column_stack([tab[c].to_numpy() for c in tab.column_names]), short_run.table()
    )


# ----------------------------------------------------------------- MuJoCo in the studies
@pytest.mark.mujoco
def test_reproduce_and_compare_on_mujoco(tmp_path):
    from omnihinf.experiments.compare import CompareSettings, run_compare
    from omnihinf.experiments.reproduce import plant_label, reproduce

    s = reproduce(
        tmp_path / "r", duration=0.02, plots=False, jobs=1, only=["path1"], plant="mujoco"
    )
    assert s["path1"]["plant"] == "mujoco" and plant_label(s) == "mujoco"
    settings = json.loads((tmp_path / "r" / "settings.json").read_text())
    assert settings["plant"] == "mujoco"
    rows = run_compare(
        tmp_path / "c",
        ["hinf"],
        ["nominal"],
        ["path1"],
        CompareSettings(duration=0.02, plant="mujoco"),
    )
    assert rows[0]["status"] == "ok"
    assert "plant: mujoco" in (tmp_path / "c" / "comparison.md").read_text()
    rigid = run_compare(
        tmp_path / "c2", ["hinf"], ["nominal"], ["path1"], CompareSettings(duration=0.02)
    )
    assert rigid[0]["rmse_pos"] != rows[0]["rmse_pos"]


def test_reproduce_tables_name_the_plant():
    from omnihinf.experiments.reproduce import plant_label

    assert plant_label({"a": {"plant": "rigid"}, "b": {}}) == "rigid"
    assert plant_label({"a": {"plant": "mujoco"}}) == "mujoco"


# ----------------------------------------------------------------- help texts
@pytest.mark.parametrize("cmd", ["simulate", "reproduce", "compare", "montecarlo"])
def test_help_texts(runner, cmd):
    out = runner.invoke(main, [cmd, "--help"], terminal_width=200).output
    assert "(issue" not in out
    seed = [ln for ln in out.splitlines() if ln.strip().startswith("--seed")]
    assert seed and "Seed of every" in " ".join(out.split("--seed")[1].split()[:6])
    if cmd != "simulate":
        assert "--fresh" in out
    if cmd in ("reproduce", "compare"):
        assert "--plant" in out
