"""Route planning: waypoints -> C2 path -> toppra timing under the torque limits."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf import ConfigError, RunConfig, run
from omnihinf.cli import main
from omnihinf.control.hinf import feedforward_torque
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import PRESETS
from omnihinf.planning.result import inverse_dynamics
from omnihinf.sim.references import CSVPath, get_reference

pytestmark = pytest.mark.plan

ROUTE = np.array([[0.0, 0.0], [0.6, 0.3], [1.2, 0.0], [1.5, 0.6]])
POSED = np.array([[0.0, 0.0, 3.0], [0.5, 0.2, -3.0], [0.9, 0.6, -2.0], [0.9, 0.6, -1.0]])


def _plan(preset="default", route=ROUTE, **kw):
    from omnihinf.planning.plan import plan

    kw.setdefault("vmax", 2.0)
    kw.setdefault("wmax", 4.0)
    return plan(route, PRESETS[preset], n_grid=200, **kw)


@pytest.fixture(scope="module")
def plans():
    return {name: _plan(name) for name in PRESETS}


def _independent_torques(model, t, ref):
    """Minimum-norm torques by least squares on f, g (not the planner's code)."""
    x, dx = ref.sample(t)
    rows = [1, 3, 5]
    need = dx[:, rows] - model.f(x)[:, rows]
    G = model.g(x)[:, rows, :]
    return np.stack([np.linalg.lstsq(G[k], need[k], rcond=None)[0] for k in range(len(t))])


def test_passes_every_waypoint_and_csv_round_trip(plans, tmp_path):
    pl = plans["default"]
    p, _, _ = pl.reference.pose(pl.t_waypoints)
    assert np.abs(p[:, :2] - ROUTE).max() <= 1e-9
    f = pl.to_csv(tmp_path / "plan.csv")
    ref = get_reference(str(f))  # what --path reads
    assert isinstance(ref, CSVPath)
    pc, _, _ = ref.pose(pl.t_waypoints)
    assert np.abs(pc - pl.waypoints).max() <= 1e-9
    t = np.linspace(0, pl.duration, 2001)
    assert np.abs(ref.pose(t)[0] - pl.reference.pose(t)[0]).max() < 1e-4
    assert abs(ref.duration - pl.duration) < 1e-12


def test_starts_and_ends_at_rest(plans):
    for pl in plans.values():
        x, dx = pl.reference.sample(np.array([0.0, pl.duration]))
        assert np.abs(x[:, 1::2]).max() == 0.0
        assert pl.reference.initial_state()[0::2] == pytest.approx(pl.waypoints[0])


@pytest.mark.parametrize("preset", list(PRESETS))
def test_torques_within_limit_evaluated_independently(plans, preset):
    pl = plans[preset]
    t = np.linspace(0.0, pl.duration, 801)
    u = _independent_torques(pl.model, t, pl.reference)
    assert np.allclose(u, pl.torques(t), atol=1e-9)
    umax = PRESETS[preset].u_max
    assert np.abs(u).max() <= umax
    # the plan uses the margin (0.8) up to the grid's interpolation error
    assert np.abs(u).max() <= 1.05 * 0.8 * umax


@pytest.mark.parametrize("preset", list(PRESETS))
def test_some_limit_active_along_most_of_the_path(plans, preset):
    assert plans[preset].active_fraction() >= 0.8


def test_inverse_dynamics_is_the_controllers_feedforward():
    rng = np.random.default_rng(3)
    model = OmniModel(PRESETS["heavy"])
    for _ in range(5):
        q, qd, qdd = rng.normal(size=(3, 3))
        x = np.array([q[0], qd[0], q[1], qd[1], q[2], qd[2]])
        dx = np.array([qd[0], qdd[0], qd[1], qdd[1], qd[2], qdd[2]])
        assert np.allclose(
            inverse_dynamics(model, q, qd, qdd), feedforward_torque(model, x, dx), atol=1e-12
        )


@pytest.mark.parametrize("form", ["rigid", "paper"])
def test_path_coefficients_reproduce_the_inverse_dynamics(form):
    from scipy.interpolate import CubicSpline

    from omnihinf.planning.plan import path_coefficients

    model = OmniModel(PRESETS["default"], form=form)
    spl = CubicSpline([0, 1, 2], [[0, 0, 0], [1, 0.5, 0.4], [2, 0, 1.0]])
    s = np.linspace(0, 2, 7)
    q, q1, q2 = spl(s), spl(s, 1), spl(s, 2)
    a, b, c, v = path_coefficients(model, q, q1, q2)
    for sd, sdd in [(0.3, 1.0), (1.7, -2.0)]:
        u = inverse_dynamics(model, q, q1 * sd, q1 * sdd + q2 * sd**2)
        assert np.allclose(a * sdd + b * sd**2 + c + v * sd, u, atol=1e-12)


@pytest.mark.parametrize("preset", list(PRESETS))
def test_controller_tracks_the_plan(plans, preset):
    pl, p = plans[preset], PRESETS[preset]
    res = run(RunConfig(params=p, feedforward=True, dt=1e-3), reference=pl.reference)
    e = res.x[:, [0, 2]] - res.x_ref[:, [0, 2]]
    assert math.sqrt(np.mean(np.sum(e**2, axis=1))) <= 1e-3
    assert np.abs(res.u).max() <= p.u_max


def test_limits_respected():
    pl = _plan(vmax=0.8, wmax=1.5, amax=1.0, alphamax=3.0)
    pr = pl.profiles()
    r = pr["ratios"]
    assert r["speed"].max() <= 1.001 and r["yaw rate"].max() <= 1.001
    assert r["acceleration"].max() <= 1.01 and r["yaw acceleration"].max() <= 1.01
    # tighter limits take longer than the default ones
    assert pl.duration > _plan().duration


def test_heading_modes():
    pl = _plan(route=POSED, heading="given")
    th = pl.waypoints[:, 2]
    assert np.all(np.abs(np.diff(th)) < np.pi)  # unwrapped: 3.0 -> -3.0 is +0.28 rad
    p, _, _ = pl.reference.pose(pl.t_waypoints)
    assert np.abs(p - pl.waypoints).max() <= 1e-9
    assert np.allclose(np.cos(p[:, 2]), np.cos(POSED[:, 2]))
    fixed = _plan(route=POSED[:3], heading="fixed")
    assert np.ptp(fixed.reference.pose(np.linspace(0, fixed.duration, 50))[0][:, 2]) == 0
    tan = _plan(heading="tangent")  # the heading is the path's direction at each waypoint
    p, dp, _ = tan.reference.pose(tan.t_waypoints[1:-1])
    assert np.allclose(np.arctan2(dp[:, 1], dp[:, 0]), p[:, 2], atol=1e-9)


@pytest.mark.parametrize(
    "route, kw, match",
    [
        ([[0, 0]], {}, "at least 2"),
        ([[0, 0], [1, 0], [1, 0], [2, 1]], {}, "points 1 and 2"),
        ([[0, 0], [np.nan, 1], [2, 0]], {}, "NaN"),
        (ROUTE, {"vmax": 0.0}, "vmax"),
        (ROUTE, {"wmax": -1.0}, "wmax"),
        (ROUTE, {"amax": 0.0}, "amax"),
        (ROUTE, {"torque_margin": 1.5}, "torque_margin"),
        (ROUTE, {"heading": "given"}, "theta column"),
        (ROUTE, {"params": PRESETS["default"].replace(Cv=200.0)}, "cannot start"),
    ],
)
def test_bad_routes_one_line_error(route, kw, match):
    from omnihinf.planning.plan import plan

    with pytest.raises(ConfigError, match=match) as exc:
        plan(route, **kw)
    assert "\n" not in str(exc.value)


def _route_file(tmp_path, rows, header="x,y"):
    f = tmp_path / "route.csv"
    f.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return f


def test_cli_plan_and_simulate_waypoints(tmp_path):
    route = _route_file(tmp_path, ROUTE.tolist())
    out = tmp_path / "plan.csv"
    r = CliRunner().invoke(
        main, ["plan", "--waypoints", str(route), "--vmax", "2", "--wmax", "4", "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    assert out.read_text().splitlines()[0] == "t,x,y,theta"  # plain CSV: header first
    assert out.with_suffix(".png").stat().st_size > 1000
    summary = json.loads(out.with_suffix(".plan.json").read_text())
    sim = tmp_path / "sim"
    r = CliRunner().invoke(
        main,
        [
            "simulate",
            "--waypoints",
            str(route),
            "--vmax",
            "2",
            "--wmax",
            "4",
            "--feedforward",
            "--out",
            str(sim),
        ],
    )
    assert r.exit_code == 0, r.output
    m = json.loads((sim / "metrics.json").read_text())
    assert m["plan"]["duration"] == pytest.approx(summary["duration"], rel=1e-6)
    assert 0 < m["plan"]["peak_torque_ratio"] <= 1.0
    assert 0 < m["plan"]["peak_torque_run_ratio"] <= 1.0
    r = CliRunner().invoke(main, ["simulate", "--path", str(out), "--duration", "0.2"])
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize(
    "rows, opts, match",
    [
        ([[0, 0]], [], "--waypoints: 1 point"),
        ([[0, 0], [1, 0], [1, 0]], [], "--waypoints: points 1 and 2"),
        ([[0, 0], ["nan", 1], [2, 0]], [], "not finite"),
        ([[0, 0], [1, 0]], ["--vmax", "0"], "--vmax"),
        ([[0, 0], [1, 0]], ["--torque-margin", "-0.5"], "--torque-margin"),
    ],
)
def test_cli_bad_routes_exit_2(tmp_path, rows, opts, match):
    route = _route_file(tmp_path, rows)
    r = CliRunner().invoke(
        main, ["plan", "--waypoints", str(route), "--out", str(tmp_path / "p.csv"), *opts]
    )
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and match in lines[0]


def test_cli_simulate_needs_one_of_path_and_waypoints(tmp_path):
    r = CliRunner().invoke(main, ["simulate"])
    assert r.exit_code == 2 and "--path / --waypoints" in r.output
