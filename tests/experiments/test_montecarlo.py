"""Monte-Carlo study on the batch simulator (simulate_batch in use): determinism,
independence of the chunking, resume, recorded divergence, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf import RobotParams
from omnihinf.cli import main
from omnihinf.errors import ConfigError, SimulationError
from omnihinf.model.equations import OmniModel
from omnihinf.sim.references import get_reference

pytestmark = pytest.mark.core

from omnihinf.experiments.montecarlo import monte_carlo  # noqa: E402
from omnihinf.sim.batch import simulate_batch  # noqa: E402
from omnihinf.sim.randomize import VARIED, draw_params  # noqa: E402

KW = {"path": "path1", "robots": 5, "spread": 0.3, "duration": 0.2, "seed": 3}


def test_draws_seeded_and_within_spread():
    nom = RobotParams()
    a = [draw_params(nom, 0.3, 3, i) for i in range(20)]
    assert a == [draw_params(nom, 0.3, 3, i) for i in range(20)]
    assert a != [draw_params(nom, 0.3, 4, i) for i in range(20)]
    for p in a:
        for k in VARIED:
            assert abs(getattr(p, k) / getattr(nom, k) - 1) <= 0.3
        assert (p.r, p.d, p.I) == (nom.r, nom.d, nom.I)


def test_same_numbers_for_any_chunking(tmp_path):
    s1 = monte_carlo(out=tmp_path / "a", chunk=5, **KW)
    s2 = monte_carlo(out=tmp_path / "b", chunk=2, **KW)
    t1 = (tmp_path / "a" / "robots.csv").read_text()
    assert t1 == (tmp_path / "b" / "robots.csv").read_text()
    assert s1["rmse_position_m"] == s2["rmse_position_m"]
    assert len(t1.splitlines()) == 6 and s1["diverged"] == 0
    # the nominal controller tracks every sample (5 mm is far above what it reaches)
    assert s1["rmse_position_m"]["p100"] < 5e-3


def test_resume_skips_finished_chunks(tmp_path):
    out = tmp_path / "mc"
    monte_carlo(out=out, chunk=2, **KW)
    full = (out / "robots.csv").read_text()
    chunks = sorted((out / "chunks").glob("chunk_*.csv"))
    assert len(chunks) == 3
    chunks[-1].unlink()  # as if stopped before the last chunk
    (out / "robots.csv").unlink()
    s = monte_carlo(out=out, chunk=2, **KW)
    assert s["robots_run_in_last_run"] == 1
    assert (out / "robots.csv").read_text() == full
    with pytest.raises(ConfigError, match="other settings"):
        monte_carlo(out=out, chunk=2, **dict(KW, spread=0.1))


def test_divergence_recorded_not_fatal():
    ref = get_reference("path1")
    big = [[0.0, 0.0, 0.0], [1.7e308] * 3, [0.0, 0.0, 0.0]]
    r = simulate_batch(
        ref, OmniModel(), n=3, duration=0.05, disturbance_std=big, on_diverge="record", store=False
    )
    assert r.diverged_at.tolist() == [-1, 0, -1]
    assert np.isnan(r.rmse[1]).all()
    ok = simulate_batch(ref, OmniModel(), n=3, duration=0.05, store=False)
    np.testing.assert_array_equal(r.rmse[[0, 2]], ok.rmse[[0, 2]])
    with pytest.raises(SimulationError, match="diverged"):
        simulate_batch(ref, OmniModel(), n=3, duration=0.05, disturbance_std=big, store=False)


@pytest.mark.parametrize(
    "args,match",
    [
        (["--spread", "1.0"], "spread"),
        (["--spread", "nan"], "spread"),
        (["--robots", "0"], "robots"),
        (["--chunk", "0"], "chunk"),
        (["--duration", "-1"], "duration"),
        (["--path", "nowhere.csv"], "nowhere.csv"),
    ],
)
def test_bad_input_one_line(tmp_path, args, match):
    r = CliRunner().invoke(main, ["montecarlo", "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], r.output


def test_cli_writes_summary(tmp_path):
    out = tmp_path / "mc"
    r = CliRunner().invoke(
        main,
        [
            "montecarlo",
            "--path",
            "path1",
            "--robots",
            "3",
            "--duration",
            "0.1",
            "--estimator",
            "none",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["robots"] == 3 and s["diverged"] == 0
    assert json.loads((out / "settings.json").read_text())["estimator"] == "none"
