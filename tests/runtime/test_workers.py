"""No process of a study outlives it; SIGINT / SIGTERM stop it cleanly (real subprocesses).

Each command runs in its own session, so its processes (the command and its workers)
are exactly the live processes of that process group.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omnihinf.runtime.workers import StudyInterrupted, exit_status, remove_partial

pytestmark = pytest.mark.skipif(
    not Path("/proc/self/stat").exists(), reason="process-table checks read /proc (Linux)"
)


def _env() -> dict:
    return {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1",
    }


def _group(pgid: int) -> list[int]:
    """Live (not zombie) processes of process group ``pgid``."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
            pids.append(int(d.name))
    return pids


def _wait_gone(pgid: int, limit: float = 45.0) -> list[int]:
    end = time.monotonic() + limit
    while time.monotonic() < end:
        left = _group(pgid)
        if not left:
            return []
        time.sleep(0.1)
    return _group(pgid)


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "omnihinf", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=_env(),
        start_new_session=True,
    )


def _wait_for(p: subprocess.Popen, cond, limit: float = 90.0) -> None:
    end = time.monotonic() + limit
    while time.monotonic() < end:
        assert p.poll() is None, "the command ended before it could be stopped"
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError("the command never reached the point to stop it")


def _cleanup(p: subprocess.Popen) -> None:
    for pid in _group(p.pid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    if p.poll() is None:
        p.kill()
    p.wait()


def _cases(out: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted((out / "cases").glob("*.json"))}


def _reproduce_args(out: Path, plots: bool = False) -> list[str]:
    return ["reproduce", "--out", str(out), "--jobs", "2", "--duration", "8", "--seed", "3"] + (
        [] if plots else ["--no-plots"]
    )


def test_sigkill_leaves_no_worker_behind(tmp_path):
    out = tmp_path / "r"
    p = _start(_reproduce_args(out))
    try:
        _wait_for(p, lambda: len(_group(p.pid)) >= 3 and _cases(out))  # command + 2 workers
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        assert _wait_gone(p.pid) == []
    finally:
        _cleanup(p)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_stop_signal_keeps_finished_cases(tmp_path, sig):
    out = tmp_path / "r"
    p = _start(_reproduce_args(out, plots=sig == signal.SIGINT))
    try:
        _wait_for(p, lambda: len(_cases(out)) >= 1)
        before = _cases(out)
        os.kill(p.pid, sig)
        _, err = p.communicate(timeout=180)
        assert p.returncode == 128 + sig, err
        assert "interrupted" in err.decode()
        assert _wait_gone(p.pid) == []
        after = _cases(out)
        for name, blob in before.items():  # finished cases kept, untouched
            assert after[name] == blob
        for blob in after.values():  # every case file is complete
            json.loads(blob)
        assert not list(out.rglob("*.tmp")), "partial files left"
        assert not (out / "table1.md").exists()  # the run did not go on to the end
        if sig == signal.SIGINT:  # figures are whole files (PNG signature)
            for f in (out / "figures").glob("*.png"):
                assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        _cleanup(p)


def test_compare_sigterm_stops_with_status(tmp_path):
    out = tmp_path / "c"
    p = _start(
        [
            "compare",
            "--controllers",
            "hinf,lqr",
            "--scenarios",
            "nominal",
            "--duration",
            "6",
            "--out",
            str(out),
        ]
    )
    try:
        _wait_for(p, lambda: len(list((out / "cases").glob("*.json"))) >= 1)
        os.kill(p.pid, signal.SIGTERM)
        _, err = p.communicate(timeout=180)
        assert p.returncode == 128 + signal.SIGTERM, err
        assert _wait_gone(p.pid) == []
        assert not list(out.rglob("*.tmp"))
        for f in (out / "cases").glob("*.json"):
            json.loads(f.read_text())
        assert not (out / "comparison.csv").exists()
    finally:
        _cleanup(p)


_ORPHAN_SCRIPT = """
import os, signal, sys, time
from omnihinf.runtime.workers import WorkerPool
if __name__ == "__main__":
    pool = WorkerPool(2)
    futs = [pool.submit(time.sleep, 60) for _ in range(4)]
    time.sleep(1.0)
    print(" ".join(str(p.pid) for p in pool._procs), flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_pool_workers_exit_when_parent_is_killed(tmp_path):
    p = subprocess.Popen(
        [sys.executable, "-c", _ORPHAN_SCRIPT],
        stdout=subprocess.PIPE,
        env=_env(),
        start_new_session=True,
    )
    try:
        line, _ = p.communicate(timeout=180)
        assert p.returncode == -signal.SIGKILL
        assert len(line.split()) == 2  # two workers were running sleep(60)
        assert _wait_gone(p.pid) == []
    finally:
        _cleanup(p)


def test_remove_partial_and_exit_status(tmp_path):
    (tmp_path / "cases").mkdir()
    keep = tmp_path / "cases" / "a.json"
    keep.write_text("{}")
    tmp = tmp_path / "cases" / ".a.json.x1y2.tmp"
    tmp.write_text("{")
    assert remove_partial(tmp_path) == [tmp]
    assert keep.exists() and not tmp.exists()
    assert exit_status(StudyInterrupted(signal.SIGTERM)) == 143
    assert exit_status(KeyboardInterrupt()) == 130
