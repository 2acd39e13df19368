"""The reads-under-load benchmark stays runnable (a tiny run: 2 readers, 2 seconds)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import SHARED

ROOT = Path(__file__).resolve().parents[1]


def test_load_benchmark_runs_small(tmp_path: Path, shared: Path) -> None:
    out = tmp_path / "load.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarks.load",
            "--seconds",
            "2",
            "--readers",
            "2",
            "--nice",
            "10",
            "--out",
            str(out),
        ],
        cwd=ROOT,
        env={**os.environ, "GROUPMOOD_SHARED": str(SHARED), "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    (result,) = json.loads(out.read_text())
    assert result["worker_nice"] == 10 and result["errors"] == 0
    assert result["/recordings/{id}"]["requests"] > 0 and result["/scenes"]["requests"] > 0
    assert "worker nice 10: p95" in proc.stdout
