"""Visitors' faces: blurred in every stored or served image, uploads deleted once analysed, and
recordings deleted past their retention (real worker processes, the real demo clip, real YuNet)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from datetime import timedelta
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from fastapi.testclient import TestClient
from sqlalchemy import func, select, update

from app.db.models import FrameChunk, Recording, utcnow
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from tests.conftest import VIDEOS
from tests.service.conftest import ROOT, WorkerProcess, make_client, upload, wait_for

#: one visitor, 72 frames (the walkthrough demo has small far faces: see the README on what is blurred)
CLIP = VIDEOS / "single_face.mp4"

#: the engine's own detector, judging at YuNet's usual 0.6: at the engine's 0.4 it also takes a door
#: handle at the edge of the annotated clip's frame 62 for a 20x35 px face (looked at: no face there)
DETECTOR = make_detector(PipelineConfig.for_method("default", score_threshold=0.6))


def faces_in(jpeg: bytes) -> int:
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None, "not a JPEG"
    return len(DETECTOR.detect(image))


def served_images(client: TestClient, rid: int, frames: int, **params: Any) -> list[bytes]:
    images = []
    for n in range(1, frames + 1):
        response = client.get(f"/api/v1/recordings/{rid}/frames/{n}.jpg", params=params)
        assert response.status_code == 200, response.text
        assert response.headers["cache-control"].startswith("private")  # a picture of people: no shared cache
        images.append(response.content)
    return images


def test_blur_leaves_no_detectable_face(data_dir: Path) -> None:
    worker = WorkerProcess(data_dir, GROUPMOOD_BLUR_FACES="1").start()
    try:
        with make_client(data_dir, blur_faces=True) as client:
            rid = upload(client, CLIP)["id"]
            done = wait_for(client, rid, {"done", "failed"})
            assert done["status"] == "done", done
            frames = done["frames"]
            analysed = client.get(f"/api/v1/recordings/{rid}/frames").json()["data"]
            with_face = sum(1 for f in analysed if f["faces"])
            assert with_face > frames // 2  # the engine saw the visitor...

            scenes = client.get(f"/api/v1/recordings/{rid}/scenes").json()["data"]
            served = [client.get(s["keyframe_url"]) for s in scenes]
            assert {r.headers["cache-control"].split(",")[0] for r in served} == {"private"}
            keyframes = [r.content for r in served]
            stored = sorted((data_dir / "keyframes" / str(rid)).glob("*.jpg"))
            assert len(keyframes) == len(stored) == len(scenes) >= 1
            for jpeg in keyframes + [p.read_bytes() for p in stored]:
                assert faces_in(jpeg) == 0  # ...and no picture shows a face
            for boxes in ("1", "0"):
                found = [faces_in(j) for j in served_images(client, rid, frames, boxes=boxes)]
                assert sum(found) == 0, f"faces found in frames {[i + 1 for i, n in enumerate(found) if n]}"

        with make_client(data_dir, blur_faces=False) as plain:  # the same frames unblurred: faces found
            found = [faces_in(j) for j in served_images(plain, rid, frames, boxes="0")]
            assert sum(1 for n in found if n) >= with_face - 2
            key = scenes[0]["key_frame"]
            assert faces_in(plain.get(f"/api/v1/recordings/{rid}/frames/{key}.jpg").content) >= 1
    finally:
        worker.stop()


def test_cli_blur_faces_in_keyframes_and_annotated_video(tmp_path: Path) -> None:
    out = tmp_path / "kf"
    video = tmp_path / "annotated.mp4"
    cmd = [sys.executable, "-m", "app.cli", "analyze", str(CLIP), "--quiet", "--blur-faces"]
    cmd += ["--keyframes", str(out), "--annotate", str(video)]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=300)
    keyframes = sorted(out.glob("*.jpg"))
    assert keyframes and all(faces_in(p.read_bytes()) == 0 for p in keyframes)
    cap = cv2.VideoCapture(str(video))
    read = found = 0
    while True:
        ok, image = cap.read()
        if not ok:
            break
        read += 1
        found += len(DETECTOR.detect(image))
    cap.release()
    assert read == 72 and found == 0


def test_delete_uploads_then_retention(data_dir: Path) -> None:
    env = {"GROUPMOOD_DELETE_UPLOADS": "1", "GROUPMOOD_RETENTION_DAYS": "1", "GROUPMOOD_RETENTION_EVERY_S": "0.5"}
    worker = WorkerProcess(data_dir, **env).start()
    try:
        with make_client(data_dir) as client:
            old, new = upload(client, CLIP)["id"], upload(client, CLIP)["id"]
            for rid in (old, new):
                assert wait_for(client, rid, {"done", "failed"})["status"] == "done"
            # the videos are gone, results and key frames stay, and the API says so
            assert list((data_dir / "uploads").glob("*")) == []
            assert client.get(f"/api/v1/recordings/{old}").json()["frames"] == 72
            keyframe = client.get(client.get(f"/api/v1/recordings/{old}/scenes").json()["data"][0]["keyframe_url"])
            assert keyframe.status_code == 200
            frame = client.get(f"/api/v1/recordings/{old}/frames/10.jpg")
            assert frame.status_code == 404 and "keeps no video" in frame.json()["detail"]
            assert client.post(f"/api/v1/recordings/{old}/reanalyze", json={}).status_code == 409

            sessions = client.app.state.sessions  # type: ignore[attr-defined]
            with sessions() as session:
                session.execute(
                    update(Recording).where(Recording.id == old).values(created_at=utcnow() - timedelta(days=2))
                )
                session.commit()
            deadline = time.monotonic() + 30
            while client.get(f"/api/v1/recordings/{old}").status_code != 404:
                assert time.monotonic() < deadline, "the expired recording was not deleted"
                time.sleep(0.2)
            with sessions() as session:
                count = session.scalar(
                    select(func.count()).select_from(FrameChunk).where(FrameChunk.recording_id == old)
                )
                assert count == 0
            assert not (data_dir / "keyframes" / str(old)).exists()
            assert client.get(f"/api/v1/recordings/{new}").json()["status"] == "done"  # within retention: kept
            assert (data_dir / "keyframes" / str(new)).is_dir()

        # this worker stored its key frames unblurred: they show the face; with blur_faces the API
        # still serves them blurred (blurring turned on after the fact)
        stored = sorted((data_dir / "keyframes" / str(new)).glob("*.jpg"))
        assert stored and all(faces_in(p.read_bytes()) >= 1 for p in stored)
        with make_client(data_dir, blur_faces=True) as blurred:
            for scene in blurred.get(f"/api/v1/recordings/{new}/scenes").json()["data"]:
                assert faces_in(blurred.get(scene["keyframe_url"]).content) == 0
    finally:
        worker.stop()


def test_live_viewers_and_live_key_frames_see_no_face(data_dir: Path) -> None:
    cap = cv2.VideoCapture(str(CLIP))
    frames = []
    while len(frames) < 30:
        ok, image = cap.read()
        assert ok
        frames.append(cv2.imencode(".jpg", image)[1].tobytes())
    cap.release()
    assert faces_in(frames[0]) == 1  # what the robot sends shows the face
    worker = WorkerProcess(data_dir, GROUPMOOD_BLUR_FACES="1").start()
    try:
        with make_client(data_dir, blur_faces=True) as client, client.websocket_connect("/api/v1/stream") as robot:
            robot.send_text(json.dumps({"site": "Hall", "fps": 15}))
            rid = robot.receive_json()["recording"]
            seen = []
            with client.websocket_connect(f"/api/v1/recordings/{rid}/live") as viewer:
                for jpeg in frames:
                    robot.send_bytes(jpeg)
                    answer = robot.receive_json()
                    assert viewer.receive_json()["frame"] == answer["frame"]
                    seen.append((answer, viewer.receive_bytes()))
                robot.send_text("end")
                assert robot.receive_json()["type"] == "closed"
            assert sum(1 for answer, _ in seen if answer["faces"]) > 20
            assert [faces_in(jpeg) for _, jpeg in seen] == [0] * len(seen)
            stored = sorted((data_dir / "keyframes" / str(rid)).glob("*.jpg"))
            assert stored and all(faces_in(p.read_bytes()) == 0 for p in stored)
    finally:
        worker.stop()


def test_a_live_key_frame_kept_for_the_final_pass_is_blurred_too(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from app.pipeline.types import Face, FrameResult, Scene
    from app.worker.live_final import redraw_key_frames, write_key_frame

    image = cv2.imread(str(CLIP.with_name("multi_face.jpg")))
    boxes = DETECTOR.detect(image)
    assert len(boxes) >= 3  # a group of visitors
    frame = FrameResult(1, 0.0, None, tuple(Face(b, (0, 0, 0, 1, 0, 0, 0)) for b in boxes), None)
    scene = Scene(1, 1, 1, None, 1, len(boxes))
    jpeg = cv2.imencode(".jpg", image)[1].tobytes()
    for blur in (True, False):
        ctx: Any = SimpleNamespace(settings=SimpleNamespace(keyframes_dir=tmp_path / str(blur), blur_faces=blur))
        write_key_frame(ctx, 7, scene, frame, jpeg, keep_source=True)
        (source,) = (tmp_path / str(blur) / "7").glob(".scene_001.*.source.jpg")
        assert (faces_in(source.read_bytes()) == 0) is blur  # kept blurred only when faces are to be
        analysis = SimpleNamespace(scenes=[scene], frames=[frame])
        redraw_key_frames(ctx, 7, analysis)  # type: ignore[arg-type]
        assert [p.name for p in (tmp_path / str(blur) / "7").iterdir()] == ["scene_001.jpg"]
