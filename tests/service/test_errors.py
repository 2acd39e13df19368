"""Errors that neither leak nor shout: a failure reason names the file, never the server's folders; a
truncated MP4 says it looks cut short; writing an output to a FIFO or device writes into it instead
of renaming a regular file over it (as root, `--json /dev/null` deleted /dev/null)."""

from __future__ import annotations

import json
import os
import stat
import threading
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.pipeline.export import write_csv, write_json
from app.pipeline.sources import SourceError, open_source, without_paths
from tests.conftest import VIDEOS
from tests.service.conftest import WorkerProcess, upload, wait_for

CUT_SHORT = "the file looks cut short"


def cut_mp4(folder: Path) -> Path:
    """single_face.mp4 keeps its index (moov) at the end, as most cameras write it: half has none."""
    data = (VIDEOS / "single_face.mp4").read_bytes()
    out = folder / "cut.mp4"
    out.write_bytes(data[: len(data) // 2])
    return out


def test_a_truncated_mp4_says_it_looks_cut_short(tmp_path: Path) -> None:
    with pytest.raises(SourceError) as refused:
        open_source(cut_mp4(tmp_path))
    assert refused.value.reason.startswith(CUT_SHORT) and "copy or export it again" in refused.value.reason
    (tmp_path / "junk.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + os.urandom(4000))  # boxes run past the end
    with pytest.raises(SourceError, match=CUT_SHORT):
        open_source(tmp_path / "junk.mp4")
    (tmp_path / "noise.mkv").write_bytes(os.urandom(5000))  # not an MP4 at all: the old message
    with pytest.raises(SourceError, match="unknown container or codec"):
        open_source(tmp_path / "noise.mkv")


@pytest.mark.parametrize(
    ("text", "shown"),
    [
        ("internal error: [Errno 2] No such file or directory: '{root}/data/uploads/ab12.mp4'", "'ab12.mp4'"),
        ("{root}/models/mine.pt: not a groupmood model file", "mine.pt: not a"),
        ("see http://example.org/a/b and 3/4 of it", "see http://example.org/a/b and 3/4 of it"),
    ],
)
def test_failure_reasons_lose_the_server_s_folders(text: str, shown: str, tmp_path: Path) -> None:
    (tmp_path / "data" / "uploads").mkdir(parents=True)  # the server's folders exist on the server
    (tmp_path / "models").mkdir()
    reason = without_paths(text.format(root=tmp_path))
    assert shown in reason and str(tmp_path) not in reason


def test_a_ros_topic_is_no_server_path() -> None:
    text = "2 image topics, choose one with --topic: /pepper/camera/front/image_raw, /cam/image_raw"
    assert without_paths(text) == text


def test_a_failed_job_s_reason_names_no_server_path(
    client: TestClient, worker: WorkerProcess, data_dir: Path, tmp_path: Path
) -> None:
    rid = upload(client, cut_mp4(tmp_path))["id"]
    failed = wait_for(client, rid, {"done", "failed"})
    assert failed["status"] == "failed" and failed["error"].startswith(CUT_SHORT), failed
    assert str(data_dir) not in failed["error"] and "/uploads/" not in failed["error"]


def _analysis() -> object:
    from app.pipeline.types import Analysis, SourceInfo

    return Analysis(SourceInfo("v.mp4", 0, 30.0, 640, 360), {}, [], (), None)


def _read_fifo(fifo: Path, into: list[bytes]) -> threading.Thread:
    def read() -> None:
        with fifo.open("rb") as f:
            into.append(f.read())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    return reader


@pytest.mark.parametrize("write", [write_json, write_csv], ids=["json", "csv"])
def test_an_output_to_a_fifo_is_written_into_it_not_replaced(tmp_path: Path, write: object) -> None:
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = _read_fifo(fifo, got)
    write(_analysis(), fifo)  # type: ignore[operator]
    reader.join(20)
    assert stat.S_ISFIFO(fifo.stat().st_mode), "the FIFO was replaced by a regular file"
    assert got and got[0], "nothing reached the reader"
    if write is write_json:
        assert json.loads(got[0])["schema"].startswith("groupmood.analysis")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.fifo"]  # no temp file left beside it
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_a_regular_output_is_still_replaced_whole(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    target.write_text("old")
    write_json(_analysis(), target)  # type: ignore[arg-type]
    assert json.loads(target.read_text())["schema"].startswith("groupmood.analysis")
