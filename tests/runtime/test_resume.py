"""Long runs lose nothing: ``omnihinf reproduce`` killed with SIGKILL mid-run and rerun
gives byte-identical tables, without redoing finished cases."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omnihinf.experiments.reproduce import case_configs
from omnihinf.io import atomic_write_text

TABLES = (
    "table1.md",
    "table1.csv",
    "table2.md",
    "table2.csv",
    "table3.md",
    "table3.csv",
    "table3_bw.md",
    "table3_bw.csv",
    "setpoints.md",
    "summary.md",
)
DURATION = "0.3"  # s per case (hidden option of the CLI, for tests)


def _cmd(out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "omnihinf",
        "reproduce",
        "--out",
        str(out),
        "--seed",
        "7",
        "--no-plots",
        "--jobs",
        "1",
        "--duration",
        DURATION,
    ]


def _env() -> dict:
    return {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "NUMBA_NUM_THREADS": "1",
    }


def _cases(out: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted((out / "cases").glob("*.json"))}


@pytest.mark.slow
def test_sigkill_and_resume_gives_identical_tables(tmp_path):
    total = len(case_configs(7))
    a, b = tmp_path / "interrupted", tmp_path / "straight"
    p = subprocess.Popen(_cmd(a), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env())
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        if p.poll() is not None or len(_cases(a)) >= 3:
            break
        time.sleep(0.02)
    assert p.poll() is None, "reproduce finished before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    before = _cases(a)
    assert 3 <= len(before) < total
    for blob in before.values():  # every case file on disk is complete JSON
        json.loads(blob)
    assert not (a / "table1.md").exists()

    subprocess.run(
        _cmd(a), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env()
    )
    after = _cases(a)
    assert len(after) == total
    for name, blob in before.items():  # finished cases were not redone
        assert after[name] == blob
    settings = json.loads((a / "settings.json").read_text())
    assert settings["cases_run_in_last_run"] == total - len(before)

    subprocess.run(
        _cmd(b), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env()
    )
    for t in TABLES:
        assert (a / t).read_bytes() == (b / t).read_bytes(), t


def test_atomic_write_keeps_old_file_on_failure(tmp_path, monkeypatch):
    f = tmp_path / "x.txt"
    atomic_write_text(f, "old\n")

    def boom(*_a, **_k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        atomic_write_text(f, "new\n")
    assert f.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]  # no temporary left
