"""A truncated recording says so: expected vs decoded frames in the CLI summary, the JSON document,
the recording and the REST export (the timeline page: tests/web/test_decode_warning.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import VIDEOS
from tests.service.serve_process import ROOT, ServeProcess

VIDEO = "WolfgangLanger_Pexels.mp4"  # 472 frames


def truncated_copy(folder: Path, fraction: float = 0.3) -> Path:
    data = (VIDEOS / VIDEO).read_bytes()
    out = folder / "truncated.mp4"
    out.write_bytes(data[: int(len(data) * fraction)])
    return out


def test_the_cli_summary_and_json_say_how_much_of_a_truncated_video_was_read(tmp_path: Path, shared: Path) -> None:
    video = truncated_copy(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "analyze", str(video), "--json", str(tmp_path / "a.json")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "a.json").read_text())
    decoded = doc["source"]["frames"]
    assert doc["source"]["expected_frames"] == 472 and 0 < decoded < 472
    assert len(doc["frames"]) == decoded
    assert f"warning: only {decoded} of the 472 frames the file announces could be decoded (truncated?)" in proc.stdout


def test_a_whole_video_gives_no_warning_and_its_expected_frames(tmp_path: Path, shared: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "analyze", str(VIDEOS / VIDEO), "--json", str(tmp_path / "a.json")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stdout
    source = json.loads((tmp_path / "a.json").read_text())["source"]
    assert source["frames"] == source["expected_frames"] == 472


@pytest.fixture
def serve(tmp_path: Path, shared: Path) -> ServeProcess:
    s = ServeProcess(tmp_path / "data").start()
    yield s  # type: ignore[misc]
    s.stop()


def test_the_service_keeps_and_serves_the_decode_report(serve: ServeProcess, tmp_path: Path) -> None:
    rid = serve.upload(truncated_copy(tmp_path))["id"]
    body = serve.wait_for(rid, {"done", "failed"}, timeout=120)
    assert body["status"] == "done", body
    assert body["expected_frames"] == 472 and 0 < body["frames"] < 472
    assert body["decode_warning"].startswith(f"only {body['frames']} of the 472 frames")
    status, doc = serve.get(f"/api/v1/recordings/{rid}/export.json")
    assert status == 200
    assert doc["source"]["expected_frames"] == 472 and doc["source"]["frames"] == body["frames"]
