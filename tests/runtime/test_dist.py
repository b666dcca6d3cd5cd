"""Studies on a real Dask LocalCluster: same numbers as in-process, a worker killed by PID
costs only its chunk, nothing outlives the command, bad engine input exits 2."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omnihinf import ConfigError
from omnihinf.experiments.points import Chunk

pytestmark = pytest.mark.dist

DUR = 0.6


def _env() -> dict:
    return {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1",
    }


@pytest.fixture(scope="module")
def client():
    from omnihinf.runtime.dist import open_client

    with open_client(workers=2) as c:
        yield c


def _points():
    from omnihinf.experiments.sweep import make_points, parse_grid

    return make_points(parse_grid(["rho_ratio=1.5,3", "spread=0.1,0.4"]))


def test_cluster_equals_in_process_in_any_order(tmp_path, client):
    import pandas as pd

    from omnihinf.experiments.points import run_chunk
    from omnihinf.experiments.sweep import read_dataset, run_sweep
    from omnihinf.runtime.dist import run_chunks

    pts = _points()
    run_sweep(pts, tmp_path / "here", robots=4, chunk=2, duration=DUR, report=False)
    here = read_dataset(tmp_path / "here").drop(columns="wall_s")
    # the same study's chunks on the cluster, submitted in reverse order
    chunks = [Chunk(k, p, lo, lo + 2, 0, 1e-3, DUR) for k, p in enumerate(pts) for lo in (2, 0)]
    got = []
    run_chunks(run_chunk, chunks, client, lambda c, cols: got.append(pd.DataFrame(cols)))
    there = pd.concat(got).sort_values(["point", "robot_index"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(there.drop(columns="wall_s"), here, check_dtype=False)


def test_worker_killed_by_pid_costs_only_its_chunk(tmp_path, client):
    import pandas as pd

    from omnihinf.experiments.sweep import read_dataset, run_sweep

    pts = _points()
    kw = dict(robots=6, chunk=2, duration=1.5, report=False)
    run_sweep(pts, tmp_path / "ref", **kw)
    pids: dict = {}
    killed: list = []

    def on_client(c):
        pids.update(c.run(os.getpid))

    def progress(info):
        if info["chunks_done"] == 2 and not killed:  # mid-run: 10 of 12 chunks to go
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    run_sweep(
        pts,
        tmp_path / "dist",
        scheduler=client.scheduler.address,
        progress=progress,
        on_client=on_client,
        **kw,
    )
    assert killed
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    a = read_dataset(tmp_path / "dist").drop(columns="wall_s")
    b = read_dataset(tmp_path / "ref").drop(columns="wall_s")
    pd.testing.assert_frame_equal(a, b)


def test_montecarlo_on_cluster_equals_in_process(tmp_path, client):
    from omnihinf.experiments.montecarlo import monte_carlo

    kw = dict(path="path1", robots=6, spread=0.3, seed=2, chunk=2, duration=DUR)
    monte_carlo(out=tmp_path / "a", **kw)
    monte_carlo(out=tmp_path / "b", scheduler=client.scheduler.address, **kw)
    assert (tmp_path / "a" / "robots.csv").read_bytes() == (
        tmp_path / "b" / "robots.csv"
    ).read_bytes()


def test_engine_input_checked():
    from omnihinf.runtime.dist import check_engine, open_client

    with pytest.raises(ConfigError, match="not both"):
        check_engine("tcp://127.0.0.1:1", 2)
    with pytest.raises(ConfigError, match="workers"):
        check_engine(None, 0)
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="^scheduler: cannot reach"):
        with open_client(scheduler="tcp://127.0.0.1:9", connect_timeout=1.0):
            pass
    assert time.monotonic() - t0 < 30  # a hang guard, not a timing claim


# ------------------------------------------------------------------- the command
def _group(pgid: int) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            f = stat[stat.rindex(")") + 2 :].split()
            if int(f[2]) == pgid and f[0] not in ("Z", "X"):
                pids.append(int(d.name))
    return pids


def _sweep_cmd(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "omnihinf",
        "sweep",
        "--grid",
        "spread=0.1,0.2,0.3",
        "--grid",
        "q_scale=0.5,1",
        "--robots",
        "4",
        "--chunk",
        "2",
        "--duration",
        "3",
        "--out",
        str(out),
        "--no-plots",
        *extra,
    ]


def _parts(out: Path) -> list[Path]:
    return sorted((out / "dataset").glob("part-*.parquet"))


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_sweep_leaves_no_cluster_and_resumes(tmp_path, sig):
    out = tmp_path / "s"
    p = subprocess.Popen(
        _sweep_cmd(out, "--workers", "2"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=_env(),
        start_new_session=True,
    )
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end and not _parts(out):
            assert p.poll() is None, p.stderr.read().decode()
            time.sleep(0.05)
        assert _parts(out) and p.poll() is None
        os.kill(p.pid, sig)
        _, err = p.communicate(timeout=90)
        if sig == signal.SIGTERM:
            assert p.returncode == 143, err.decode()
        end = time.monotonic() + 45
        while _group(p.pid) and time.monotonic() < end:
            time.sleep(0.2)
        assert _group(p.pid) == []  # no worker or nanny of the command left
        before = {f.name: f.read_bytes() for f in _parts(out)}
        assert 1 <= len(before) < 12
        if sig == signal.SIGTERM:  # a SIGKILL may land inside an atomic write
            assert not list(out.rglob("*.tmp"))
        r = subprocess.run(_sweep_cmd(out), capture_output=True, env=_env(), timeout=300)
        assert r.returncode == 0, r.stderr.decode()
        after = {f.name: f.read_bytes() for f in _parts(out)}
        assert len(after) == 12 and not list(out.rglob("*.tmp"))  # the resume cleans up
        for name, blob in before.items():  # finished chunks kept, not rerun
            assert after[name] == blob
    finally:
        for pid in _group(p.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if p.poll() is None:
            p.kill()
            p.wait()


@pytest.mark.parametrize(
    "args, match",
    [
        (["--grid", "mass=1,2"], "--grid: unknown sweep key 'mass'"),
        (["--grid", "q_scale="], "--grid: q_scale has an empty list"),
        (["--scheduler", "tcp://127.0.0.1:9"], "--scheduler: cannot reach"),
        (["--workers", "0"], "--workers: need a whole number"),
    ],
)
def test_sweep_bad_input_one_line_exit_2(tmp_path, args, match):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "omnihinf",
            "sweep",
            *args,
            "--robots",
            "1",
            "--duration",
            "0.2",
            "--out",
            str(tmp_path / "x"),
        ],
        capture_output=True,
        env=_env(),
        timeout=120,
    )
    err = r.stderr.decode().strip()
    assert r.returncode == 2, err
    assert err.startswith("error: ") and match in err and len(err.splitlines()) == 1, err


def test_sweep_out_with_other_settings_exit_2(tmp_path):
    out = tmp_path / "s"
    base = [
        sys.executable,
        "-m",
        "omnihinf",
        "sweep",
        "--robots",
        "1",
        "--duration",
        "0.2",
        "--out",
        str(out),
        "--no-plots",
    ]
    subprocess.run(base, check=True, capture_output=True, env=_env(), timeout=120)
    r = subprocess.run(base + ["--spread", "0.3"], capture_output=True, env=_env(), timeout=120)
    err = r.stderr.decode().strip()
    assert r.returncode == 2 and err.startswith("error: --out:") and len(err.splitlines()) == 1, err
