"""The live websocket, end to end: frames of a real video in, answers out, a stored recording."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import cv2
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.pipeline.analyzer import FrameAnalyzer
from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.run import smooth_recording
from app.pipeline.sources import decode_image
from app.pipeline.types import Frame
from tests.conftest import VIDEOS
from tests.service.conftest import WorkerProcess, make_client


def jpeg_frames(path: Path, limit: int | None = None) -> list[bytes]:
    cap = cv2.VideoCapture(str(path))
    frames = []
    while limit is None or len(frames) < limit:
        ok, image = cap.read()
        if not ok:
            break
        frames.append(cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes())
    cap.release()
    return frames


def test_stream_a_video_and_store_it(client: TestClient, worker: WorkerProcess, data_dir: Path) -> None:
    frames = jpeg_frames(VIDEOS / "face_noface.mov")
    answers = []
    with client.websocket_connect("/api/v1/stream") as ws:
        hello = {"site": "Conference", "robot": "pepper-1", "fps": 26, "beta": 10, "answer_within_ms": 0}
        ws.send_text(json.dumps(hello))  # each frame waits for its reading
        ready = ws.receive_json()
        assert ready["type"] == "ready"
        for i, jpeg in enumerate(frames):
            if i % 2:
                ws.send_text(json.dumps({"jpeg": base64.b64encode(jpeg).decode(), "ts": i / 26}))
            else:
                ws.send_bytes(jpeg)
            answers.append(ws.receive_json())  # one at a time: nothing is dropped
        ws.send_text("end")
        closed = ws.receive_json()
    assert [a["frame"] for a in answers] == list(range(1, len(frames) + 1))
    assert all(a["dropped"] == 0 for a in answers)
    assert answers[0]["events"][0] == {"type": "scene_started", "scene": 1, "start_frame": 1, "start_s": 0.0}
    assert answers[1]["client_ts"] == pytest.approx(1 / 26)
    assert answers[0]["faces"] and answers[0]["faces"][0]["label"] and answers[0]["emotion"] is not None
    assert answers[-1]["faces"] == [] and answers[-1]["emotion"] is None  # the face has gone
    ended = [e for a in answers for e in a["events"] if e["type"] == "scene_ended"] + closed["events"]
    assert closed["type"] == "closed" and closed["frames"] == len(frames)
    assert len(ended) == closed["scenes"]

    rid = ready["recording"]
    rec = client.get(f"/api/v1/recordings/{rid}").json()
    assert rec["status"] == "done" and rec["kind"] == "live" and rec["site"] == "Conference"
    assert rec["frames"] == len(frames) and rec["robot"] == "pepper-1"
    stored = client.get(f"/api/v1/recordings/{rid}/frames").json()
    assert [f["number"] for f in stored["data"]] == list(range(1, len(frames) + 1))
    # what the worker did, done again here: answers smoothed forward, the stored frames both ways
    config = PipelineConfig.for_method("default", beta=10).for_live()
    analyzer = FrameAnalyzer(config, make_detector(config), make_classifier(config.model), record_raw=True)
    images = [decode_image(jpeg, 40_000_000, name=f"frame {i}") for i, jpeg in enumerate(frames, 1)]
    forward = [analyzer.process([Frame(i, im, (i - 1) / 26)])[0] for i, im in enumerate(images, 1)]
    assert [a["emotion"] for a in answers] == [None if f.emotion is None else str(f.emotion) for f in forward]
    assert analyzer.raw_frames is not None
    both_ways = smooth_recording(analyzer.raw_frames, config, 26.0)
    assert [f["emotion"] for f in stored["data"]] == [None if f.emotion is None else str(f.emotion) for f in both_ways]
    assert [[x["label"] for x in f["faces"]] for f in stored["data"]] == [[x.label for x in f.faces] for f in both_ways]
    assert [[x["label"] for x in a["faces"]] for a in answers] != [
        [x["label"] for x in f["faces"]] for f in stored["data"]
    ]
    scenes = client.get(f"/api/v1/recordings/{rid}/scenes").json()["data"]
    assert [(s["number"], s["start_frame"], s["end_frame"]) for s in scenes] == [
        (e["scene"], e["start_frame"], e["end_frame"]) for e in ended
    ]
    assert client.get(scenes[0]["keyframe_url"]).content[:2] == b"\xff\xd8"
    kept = sorted(p.name for p in (data_dir / "keyframes" / str(rid)).iterdir())
    assert kept == [f"scene_{s['number']:03d}.jpg" for s in scenes]  # drawn again; their sources gone
    offline = client.get(f"/api/v1/recordings/{rid}/export.json").json()
    assert [s["end_frame"] for s in offline["scenes"]] == [e["end_frame"] for e in ended]


def test_a_burst_faster_than_the_worker_reads_is_answered_in_full_in_order(
    client: TestClient, worker: WorkerProcess
) -> None:
    """40 frames sent at once, far faster than the worker reads: each is answered, in order; the
    ones that could not be read in time from their tracks, saying how stale their readings are."""
    fps = 15
    frames = jpeg_frames(VIDEOS / "WolfgangLanger_Pexels.mp4", limit=40)
    with client.websocket_connect("/api/v1/stream") as ws:
        ws.send_text(json.dumps({"fps": fps}))
        rid = ws.receive_json()["recording"]
        for jpeg in frames:
            ws.send_bytes(jpeg)
        ws.send_text("end")
        answers = []
        while True:
            message = ws.receive_json()
            if message["type"] == "closed":
                break
            answers.append(message)
    assert [a["type"] for a in answers] == ["frame"] * len(frames)
    assert [a["seq"] for a in answers] == list(range(1, len(frames) + 1))
    assert [a["frame"] for a in answers] == list(range(1, len(frames) + 1))
    assert message["dropped"] == 0 and message["frames"] == len(frames)
    kinds = [a["answer"] for a in answers]
    assert kinds[0] == "read" and "tracks" in kinds and set(kinds) <= {"read", "tracks"}
    for a in answers:
        if a["answer"] == "read":
            assert a["read_frame"] == a["frame"] and a["stale_frames"] == 0 and a["stale_s"] == 0
        else:  # the tracks of an earlier frame read, moved on to this one's time
            assert a["stale_frames"] == a["frame"] - a["read_frame"] >= 1
            assert a["stale_s"] == pytest.approx(a["stale_frames"] / fps, abs=1e-3)
            assert a["faces"], "the face tracked on the frame read is carried to the frames after it"
            assert all(f["track"] is not None for f in a["faces"])
    read_from = [a["read_frame"] for a in answers]
    assert read_from == sorted(read_from), "no frame is answered from readings older than an earlier frame's"
    stored = client.get(f"/api/v1/recordings/{rid}/frames").json()
    assert [f["number"] for f in stored["data"]] == list(range(1, len(frames) + 1))


def test_oversized_message_closes_with_1009(data_dir: Path, worker: WorkerProcess) -> None:
    with make_client(data_dir, ws_max_message_bytes=10_000) as client, client.websocket_connect("/api/v1/stream") as ws:
        ws.send_text("{}")
        ws.receive_json()
        ws.send_bytes(b"\xff\xd8" + b"0" * 20_000)
        with pytest.raises(WebSocketDisconnect) as info:
            ws.receive_json()
            ws.receive_json()
        assert info.value.code == 1009


def test_bad_first_message_and_bad_frames(client: TestClient, worker: WorkerProcess) -> None:
    with client.websocket_connect("/api/v1/stream") as ws:
        ws.send_text('{"beta": 0}')
        assert "beta" in ws.receive_json()["message"]
    with client.websocket_connect("/api/v1/stream") as ws:
        ws.send_text("{}")
        ws.receive_json()
        ws.send_bytes(b"not a jpeg")
        assert ws.receive_json()["type"] == "error"
        ws.send_text('{"jpeg": "%%%"}')
        assert "base64" in ws.receive_json()["message"]


def test_token_and_origin_checks(data_dir: Path) -> None:
    with make_client(data_dir, host="0.0.0.0", api_token="t0k", allowed_origins=["http://robot.local"]) as client:
        with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect("/api/v1/stream") as ws:
            ws.receive_json()
        assert info.value.code == 1008
        with (
            pytest.raises(WebSocketDisconnect) as info,
            client.websocket_connect("/api/v1/stream?token=t0k", headers={"origin": "http://evil.example"}) as ws,
        ):
            ws.receive_json()
        assert info.value.code == 1008
