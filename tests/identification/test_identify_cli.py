"""``omnihinf identify`` / ``excite`` / ``--plant-params`` on the command line, and bad input."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf.cli import main
from omnihinf.errors import ConfigError
from omnihinf.identification import PoseLog, check_log, read_log, split_gaps
from omnihinf.model.params import PRESETS, RobotParams
from omnihinf.sim.experiment import RunConfig, run
from omnihinf.sim.references import get_reference

TRUE = PRESETS["light"]


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """A pose + torque CSV (with a time gap) and a held-out one, of the light robot."""
    d = tmp_path_factory.mktemp("logs")
    r = CliRunner().invoke(
        main,
        ["excite", "--duration", "12", "--out", str(d / "ex.csv"), "--half-width", "0.8"],
    )
    assert r.exit_code == 0, r.output
    out = {}
    for name, path, seed in (("fit", str(d / "ex.csv"), 0), ("held", "path2", 1)):
        res = run(RunConfig(path=path, params=TRUE, dt=4e-3, duration=8.0))
        rng = np.random.default_rng(seed)
        pose = res.x[:, [0, 2, 4]] + rng.normal(0, 1e-3, (res.t.size, 3))
        t = res.t + (res.t > 4.0) * 0.5 if name == "fit" else res.t  # a 0.5 s gap at 4 s
        rows = np.column_stack([t, pose, res.u])
        p = d / f"{name}.csv"
        np.savetxt(p, rows, delimiter=",", header="t,x,y,theta,u1,u2,u3,u4", comments="")
        out[name] = p
    known = d / "known.toml"
    known.write_text("".join(f"{k} = {getattr(TRUE, k)}\n" for k in ("r", "d", "I", "u_max")))
    out["known"] = known
    out["dir"] = d
    return out


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.core
def test_identify_writes_a_complete_toml_that_codegen_loads(logs, tmp_path):
    out = tmp_path / "fitted.toml"
    rep = tmp_path / "report"
    r = invoke(
        "identify", logs["fit"], "--known", logs["known"], "--validate", logs["held"],
        "--out", out, "--report", rep,
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "split at time gaps into 2 segments" in r.output
    fitted = RobotParams.from_toml(out)
    assert fitted.M == pytest.approx(TRUE.M, rel=0.03)
    assert fitted.r == TRUE.r and fitted.u_max == TRUE.u_max
    side = json.loads(out.with_suffix(".json").read_text())
    assert set(side["parameters"]) == {"M", "J", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw"}
    v = side["validation"]
    assert v["fitted"]["open_loop_rms"]["x"] < v["nominal"]["open_loop_rms"]["x"]
    for f in ("identify.json", "identify_parameters.png", "identify_validation.png"):
        assert (rep / f).is_file(), f
    r = invoke("codegen", "--params", out, "--dt", "0.002", "--out", tmp_path / "c")
    assert r.exit_code == 0, r.output
    r = invoke("simulate", "--path", "path1", "--params", out, "--duration", "0.5")
    assert r.exit_code == 0, r.output


@pytest.mark.core
def test_old_form_with_params_and_fit_inertia_loads_back(logs, tmp_path):
    nominal = tmp_path / "robot.toml"
    nominal.write_text("".join(f"{k} = {v}\n" for k, v in TRUE.as_dict().items()))
    out = tmp_path / "fit.toml"
    r = invoke("identify", logs["fit"], "--params", nominal, "--fit-inertia", "--out", out)
    assert r.exit_code == 0, r.output
    assert "identify without --known" in r.output
    back = RobotParams.from_toml(out)  # one key each: no "Cannot overwrite a value"
    assert back.M == pytest.approx(TRUE.M, rel=0.03)


def test_old_library_toml_has_no_repeated_keys():
    import tomllib

    from omnihinf.mujoco.identify import excitation, identify, log_open_loop
    from omnihinf.sim.plants import AnalyticPlant

    log = log_open_loop(AnalyticPlant(RobotParams() and _model()), excitation(duration=4.0))
    res = identify(log["t"], log["x"], log["u"], RobotParams(), fit_inertia=True)
    tomllib.loads(res.to_toml(RobotParams()))


def _model():
    from omnihinf.model.equations import OmniModel

    return OmniModel(RobotParams())


def _csv(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


@pytest.mark.parametrize(
    "case, message",
    [
        ("no_torques", "has no motor torques"),
        ("time", "time must increase strictly"),
        ("short", "samples"),
        ("bad_known", "'Mass' is not a robot parameter"),
        ("no_geometry", "r, d missing"),
        ("not_bag", "not a ROS 2 bag"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(logs, tmp_path, case, message):
    log, known = logs["fit"], logs["known"]
    if case == "no_torques":
        log = _csv(tmp_path / "a.csv", "t,x,y,theta", [[i * 0.01, 0, 0, 0] for i in range(100)])
    elif case == "time":
        rows = [[0.01 * i, 0, 0, 0, 0, 0, 0, 0] for i in range(100)]
        rows[50][0] = rows[49][0]
        log = _csv(tmp_path / "b.csv", "t,x,y,theta,u1,u2,u3,u4", rows)
    elif case == "short":
        rows = [[0.01 * i, 0.01 * i, 0, 0, 0.01, 0, 0, 0.01] for i in range(20)]
        log = _csv(tmp_path / "c.csv", "t,x,y,theta,u1,u2,u3,u4", rows)
    elif case == "bad_known":
        known = tmp_path / "k.toml"
        known.write_text(logs["known"].read_text() + "Mass = 3\n")
    elif case == "no_geometry":
        known = tmp_path / "k.toml"
        known.write_text("I = 10\n")
    elif case == "not_bag":
        log = tmp_path / "folder"
        log.mkdir()
    r = invoke("identify", log, "--known", known)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), r.output
    assert message in lines[0]


def test_bag_folder_goes_through_the_ros_reader(tmp_path, monkeypatch):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    try:
        import omnihinf.ros.bag as rb  # noqa: F401
    except ImportError:
        with pytest.raises(ConfigError, match="no ROS 2 bag reader"):
            read_log(bag, 10.0)
        return
    t = np.arange(200) * 0.01
    data = {"t": t, "x": 0.1 * t, "y": 0 * t, "theta": 0 * t}
    monkeypatch.setattr(rb, "read_pose_log", lambda path, **kw: dict(data))
    with pytest.raises(ConfigError, match="no wheel efforts"):
        read_log(bag, 10.0)
    data.update({f"effort{i}": np.full(200, 2.0) for i in range(1, 5)})
    assert read_log(bag, 10.0).u[0, 0] == pytest.approx(0.2)


def test_gaps_split_and_heading_unwrapped():
    t = np.concatenate([np.arange(100) * 0.01, 5 + np.arange(100) * 0.01])
    th = np.angle(np.exp(1j * 0.1 * np.arange(200)))  # wrapped
    log = check_log(PoseLog(t, np.column_stack([t, t, th]), np.zeros((200, 4))))
    segs = split_gaps(log)
    assert [s.n for s in segs] == [100, 100]
    assert np.all(np.diff(segs[0].pose[:, 2]) > 0)


def test_excite_reference_stays_in_its_limits(tmp_path):
    out = tmp_path / "ex.csv"
    r = invoke("excite", "--duration", "20", "--half-width", "0.5", "--torque-margin", "0.4",
               "--out", out)  # fmt: skip
    assert r.exit_code == 0, r.output
    ref = get_reference(str(out))
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.max(np.abs(data[:, 1:3])) <= 0.5 + 1e-9
    assert ref.duration == pytest.approx(20.0)
    from omnihinf.identification import excitation_reference

    ex = excitation_reference(RobotParams(), duration=20, half_width=0.5, torque_margin=0.4)
    assert ex.peak_torque <= 0.4 * RobotParams().u_max + 1e-12
    assert np.allclose(ex.pose[0], 0) and np.allclose(ex.pose[-1], 0, atol=1e-9)


def test_simulate_with_plant_params_records_both_robots(tmp_path):
    plant = tmp_path / "heavy.toml"
    plant.write_text("".join(f"{k} = {v}\n" for k, v in PRESETS["heavy"].as_dict().items()))
    r = invoke("simulate", "--path", "path1", "--plant-params", plant, "--duration", "1",
               "--out", tmp_path / "o")  # fmt: skip
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["plant_robot"]["M"] == 25.0 and m["robot"]["M"] == 10.0
