"""The CLI's first steps: the British spelling, a subcommand's own usage, a missing file before the
engine loads, and `groupmood token` (token mode's login)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.cli import main
from app.settings import Settings


def groupmood(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, timeout=60)


def test_analyse_is_analyze_and_a_missing_file_is_one_line_before_the_engine(tmp_path: Path) -> None:
    missing = tmp_path / "visit.mp4"
    probe = (
        "import sys\nfrom app.cli import main\ntry:\n    main(['analyse', sys.argv[1]])\n"
        "except SystemExit as exit_:\n    print(exit_.code, 'torch' in sys.modules, 'cv2' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", probe, str(missing)], capture_output=True, text=True, timeout=60)
    assert proc.stderr.strip() == f"groupmood analyze: error: {missing}: no such file or folder"
    assert proc.stdout.split() == ["2", "False", "False"]  # usage status, before torch or OpenCV loaded


def test_a_wrong_option_shows_the_subcommands_usage(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["analyze", "--bogus", "visit.mp4"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: groupmood analyze ") and "--beta BETA" in err
    assert "groupmood analyze: error: unrecognized arguments: --bogus" in err
    with pytest.raises(SystemExit):
        main(["dataset", "stats", "--zz", "x"])
    assert "usage: groupmood dataset stats " in capsys.readouterr().err


def test_token_prints_the_data_folders_token(tmp_path: Path) -> None:
    data = tmp_path / "data"
    proc = groupmood("token", "--data", str(data))
    assert proc.returncode == 2 and "no token in" in proc.stderr and "--host" in proc.stderr
    settings = Settings(data_dir=data, host="0.0.0.0")
    made = settings.ensure_token()
    assert made
    proc = groupmood("token", "--data", str(data))
    assert proc.returncode == 0 and proc.stdout.strip() == made


def test_token_mode_frames_the_token_after_the_log_lines(tmp_path: Path) -> None:
    from tests.web.conftest import ROOT, free_port

    data, log = tmp_path / "data", tmp_path / "serve.log"
    # 127.0.0.2: not 127.0.0.1, so login turns on, and still loopback
    command = ["serve", "--host", "127.0.0.2", "--port", str(free_port()), "--data", str(data), "--no-worker"]
    with log.open("wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", *command], cwd=ROOT, stdout=out, stderr=out)
    try:
        deadline = time.monotonic() + 60
        while "Uvicorn running" not in log.read_text() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        proc.terminate()
        proc.wait(30)
    token = (data / "api_token").read_text().strip()
    lines = log.read_text().splitlines()
    framed = [i for i, line in enumerate(lines) if line.startswith("| ")]
    assert framed and any(token in lines[i] for i in framed), lines
    assert lines[framed[0] - 1].startswith("+---") and lines[framed[-1] + 1].startswith("+---")
    assert any(f"groupmood token --data {data}" in lines[i] for i in framed)
    assert not any("alembic" in line for line in lines[framed[-1] :])  # the migrations were logged before
