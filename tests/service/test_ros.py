"""ROS bags through the service: upload (signature, topic field), a real worker, the stored result."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.bags import storage_file, video_frames, write_bag
from tests.service.conftest import WorkerProcess, upload, wait_for

TOPIC = "/pepper/camera/front/image_raw"


def test_upload_ros1_bag_and_ros2_files(client: TestClient, worker: WorkerProcess, tmp_path: Path) -> None:
    frames = video_frames(limit=20)
    stamps = [i / 10 for i in range(10)] + [5.0 + i / 10 for i in range(10)]  # a 4-second gap
    bags = [
        write_bag(tmp_path / "visit.bag", frames, stamps_s=stamps),
        storage_file(write_bag(tmp_path / "r2", frames, ros=2, kind="jpeg", stamps_s=stamps)),
        storage_file(write_bag(tmp_path / "r2m", frames, ros=2, storage="mcap", stamps_s=stamps)),
    ]
    ids = [upload(client, bag, site="Lab")["id"] for bag in bags]
    for rid in ids:
        rec = wait_for(client, rid, {"done", "failed"})
        assert rec["status"] == "done", rec
        assert rec["frames"] == 20 and rec["fps"] == 10.0
        stored = client.get(f"/api/v1/recordings/{rid}/frames").json()["data"]
        assert [f["time_s"] for f in stored] == pytest.approx(stamps, abs=1e-6)  # the gap stays
        assert sum(1 for f in stored if f["faces"]) >= 18


def test_a_bag_with_two_image_topics_needs_the_topic_field(
    client: TestClient, worker: WorkerProcess, tmp_path: Path
) -> None:
    bag = write_bag(tmp_path / "two.bag", video_frames(limit=6), extra_topics=[("/camera/depth/image_raw", "image")])
    failed = wait_for(client, upload(client, bag)["id"], {"done", "failed"})
    assert failed["status"] == "failed"
    assert "2 image topics, choose one with --topic" in failed["error"] and TOPIC in failed["error"]
    wrong = wait_for(client, upload(client, bag, topic="/nope")["id"], {"done", "failed"})
    assert wrong["status"] == "failed" and "no topic /nope in the bag" in wrong["error"]
    chosen = upload(client, bag, topic=TOPIC)
    rec = wait_for(client, chosen["id"], {"done", "failed"})
    assert rec["status"] == "done" and rec["frames"] == 6 and rec["settings"]["topic"] == TOPIC
    again = client.post(f"/api/v1/recordings/{chosen['id']}/reanalyze", json={"beta": 3})
    assert again.status_code == 202
    rec = wait_for(client, chosen["id"], {"done", "failed"})
    assert rec["status"] == "done" and rec["settings"]["topic"] == TOPIC


def test_bag_signatures_and_topic_on_a_video(client: TestClient, tmp_path: Path) -> None:
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"#ROSBAG V1.2\n" + b"\x00" * 100)
    with fake.open("rb") as f:
        refused = client.post("/api/v1/recordings", files={"file": ("fake.bag", f)})
    assert refused.status_code == 415 and "ROS bag (.bag, .db3, .mcap)" in refused.json()["detail"]
    video = Path(__file__).resolve().parents[2] / "app" / "assets" / "demo" / "single_face.mp4"
    with video.open("rb") as f:
        topic = client.post("/api/v1/recordings", files={"file": ("v.mp4", f)}, data={"topic": "/x"})
    assert topic.status_code == 422 and "only ROS bags have topics" in topic.json()["detail"]


def test_a_corrupt_bag_fails_with_its_reason(client: TestClient, worker: WorkerProcess, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "c.bag", video_frames(limit=40), kind="png", compress=True)
    data = bytearray(bag.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 4096] = b"\x00" * 4096
    bag.write_bytes(bytes(data))
    rec = wait_for(client, upload(client, bag)["id"], {"done", "failed"})
    assert rec["status"] == "failed" and f"topic {TOPIC}: corrupt data" in rec["error"]
