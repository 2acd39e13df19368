"""The REST API against a real worker process, on real short videos (tests/data)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from fastapi.testclient import TestClient

from tests.conftest import VIDEOS
from tests.service.conftest import WorkerProcess, make_client, upload, wait_for
from tests.test_cli import check_contract


def test_upload_analyse_read_export_delete(client: TestClient, worker: WorkerProcess, data_dir: Path) -> None:
    created = upload(client, VIDEOS / "single_face.mp4", site="Museum - Hall 2", title="Morning tour", beta="12")
    assert created["status"] == "queued" and created["site"] == "Museum - Hall 2"
    done = wait_for(client, created["id"], {"done", "failed"})
    assert done["status"] == "done", done
    assert done["frames"] == 72 and done["fps"] == 30.0 and done["progress"] == 1.0
    assert done["settings"]["beta"] == 12 and done["settings"]["detector"] == "yunet"
    assert done["settings"]["smooth_tau_s"] == 2.0  # the defaults resolved, as the JSON reports them
    assert done["emotion"] in {"positive", "neutral", "negative"}
    rid = created["id"]

    frames = client.get(f"/api/v1/recordings/{rid}/frames", params={"start": 10, "end": 19}).json()
    assert [f["number"] for f in frames["data"]] == list(range(10, 20))
    scenes = client.get(f"/api/v1/recordings/{rid}/scenes").json()["data"]
    assert scenes[0]["start_frame"] == 1 and scenes[-1]["end_frame"] == 72
    assert client.get(f"/api/v1/recordings/{rid}").json()["scenes"] == len(scenes)
    jpeg = client.get(scenes[0]["keyframe_url"])
    assert jpeg.status_code == 200 and jpeg.content[:2] == b"\xff\xd8"

    doc = client.get(f"/api/v1/recordings/{rid}/export.json").json()
    check_contract(doc, 72)
    assert doc["video"]["emotion"] == done["emotion"]
    assert [s["number"] for s in doc["scenes"]] == [s["number"] for s in scenes]
    rows = list(csv.DictReader(io.StringIO(client.get(f"/api/v1/recordings/{rid}/export.csv").text)))
    assert len(rows) == 72 and rows[5]["emotion"] == (doc["frames"][5]["emotion"] or "")

    listed = client.get("/api/v1/recordings", params={"site": "Museum - Hall 2"}).json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == rid
    assert client.get("/api/v1/recordings", params={"site": "elsewhere"}).json()["count"] == 0
    history = client.get("/api/v1/scenes", params={"site": "Museum - Hall 2"}).json()
    assert history["count"] == len(scenes) and history["data"][0]["recording_title"] == "Morning tour"

    assert doc["settings"] == {k: done["settings"][k] for k in doc["settings"]}
    again = client.post(f"/api/v1/recordings/{rid}/reanalyze", json={"beta": 5, "method": "paper"})
    assert again.status_code == 202, again.text
    redone = wait_for(client, rid, {"done", "failed"})
    assert redone["settings"]["method"] == "paper" and redone["settings"]["detector"] == "haar"
    assert redone["job"]["id"] != done["job"]["id"]
    listed = client.get("/api/v1/recordings").json()["data"]  # jobs and scenes fetched for the whole page
    assert listed == [client.get(f"/api/v1/recordings/{rid}").json()] and listed[0]["job"]["id"] == redone["job"]["id"]
    assert client.get(f"/api/v1/recordings/{rid}/frames").json()["count"] == 72  # replaced, not duplicated
    analyses = client.get(f"/api/v1/recordings/{rid}/analyses").json()["data"]
    assert [a["settings"]["method"] for a in analyses] == ["paper", "default"]  # both kept, newest first
    assert len(analyses[1]["frame_emotions"]) == 72 and analyses[1]["frame_emotions"][5] == doc["frames"][5]["emotion"]
    assert [s["end_frame"] for s in analyses[1]["scenes"]] == [s["end_frame"] for s in scenes]

    stored = list((data_dir / "uploads").iterdir())
    assert len(stored) == 1
    assert client.delete(f"/api/v1/recordings/{rid}").status_code == 204
    assert client.get(f"/api/v1/recordings/{rid}").status_code == 404
    assert list((data_dir / "uploads").iterdir()) == []
    assert not (data_dir / "keyframes" / str(rid)).exists()


def test_health_reports_the_worker(client: TestClient, worker: WorkerProcess) -> None:
    body = client.get("/api/v1/health").json()
    assert body == {**body, "status": "ok", "database": True, "queue": True, "worker": True}


def test_health_without_worker_is_degraded(client: TestClient) -> None:
    body = client.get("/api/v1/health").json()
    assert body["status"] == "degraded" and body["worker"] is False


def test_non_video_is_415_and_leaves_no_file(client: TestClient, data_dir: Path) -> None:
    response = client.post("/api/v1/recordings", files={"file": ("clip.mp4", b"just text " * 100, "video/mp4")})
    assert response.status_code == 415
    assert "not a video" in response.json()["detail"]
    assert list((data_dir / "uploads").iterdir()) == []


def test_too_large_is_413_with_and_without_content_length(data_dir: Path) -> None:
    with make_client(data_dir, max_upload_mb=1) as client:
        big = (VIDEOS / "WolfgangLanger_Pexels.mp4").read_bytes()  # 1.6 MB
        response = client.post("/api/v1/recordings", files={"file": ("big.mp4", big, "video/mp4")})
        assert response.status_code == 413, response.text
        boundary = "xyzzy"
        body = (
            (
                f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="big.mp4"\r\n'
                "Content-Type: video/mp4\r\n\r\n"
            ).encode()
            + big
            + f"\r\n--{boundary}--\r\n".encode()
        )

        def chunks():  # type: ignore[no-untyped-def]
            for i in range(0, len(body), 64 * 1024):
                yield body[i : i + 64 * 1024]

        response = client.post(
            "/api/v1/recordings",
            content=chunks(),
            headers={"content-type": f"multipart/form-data; boundary={boundary}"},
        )
        assert response.status_code == 413, response.text
        assert "content-length" not in {k.lower() for k in response.request.headers}  # streamed, length unknown
        assert list((data_dir / "uploads").iterdir()) == []


def test_bad_settings_and_missing_things(client: TestClient, data_dir: Path) -> None:
    with (VIDEOS / "single_face.mp4").open("rb") as f:
        r = client.post("/api/v1/recordings", files={"file": ("a.mp4", f, "video/mp4")}, data={"fusion": "vote"})
    assert r.status_code == 422 and "fusion" in r.json()["detail"]
    assert list((data_dir / "uploads").iterdir()) == []
    with (VIDEOS / "single_face.mp4").open("rb") as f:
        r = client.post("/api/v1/recordings", files={"file": ("a.mp4", f, "video/mp4")}, data={"smooth_tau_s": "-1"})
    assert r.status_code == 422 and "smooth_tau_s" in r.json()["detail"]
    assert list((data_dir / "uploads").iterdir()) == []
    assert client.post("/api/v1/recordings", data={"site": "x"}).status_code in (415, 422)
    assert client.get("/api/v1/recordings/999/scenes").status_code == 404
    assert client.get("/api/v1/recordings/999/export.json").json() == {"detail": "no recording 999"}
    assert client.get("/api/v1/recordings", params={"limit": 0}).status_code == 422


def test_an_undecodable_video_fails_its_job_with_the_reason(
    client: TestClient, worker: WorkerProcess, tmp_path: Path
) -> None:
    data = (VIDEOS / "single_face.mp4").read_bytes()
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(data[:4096])  # an mp4 signature, but truncated before any frame
    created = upload(client, broken)
    failed = wait_for(client, created["id"], {"done", "failed"})
    assert failed["status"] == "failed"
    assert "looks cut short" in failed["error"] and failed["job"]["status"] == "failed"
    assert client.get("/api/v1/health").json()["worker"] is True  # the service keeps serving
    assert client.get(f"/api/v1/recordings/{created['id']}/export.json").status_code == 409


def test_other_binds_need_the_token(data_dir: Path) -> None:
    with make_client(data_dir, host="0.0.0.0", api_token="s3cret") as client:
        assert client.get("/api/v1/recordings").status_code == 401
        assert client.get("/api/v1/recordings", headers={"Authorization": "Bearer nope"}).status_code == 401
        assert client.get("/api/v1/recordings", headers={"Authorization": "Bearer s3cret"}).status_code == 200


def test_openapi_lists_the_fixed_paths(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    for path in [
        "/api/v1/recordings",
        "/api/v1/recordings/{recording_id}",
        "/api/v1/recordings/{recording_id}/frames",
        "/api/v1/recordings/{recording_id}/scenes",
        "/api/v1/recordings/{recording_id}/export.json",
        "/api/v1/recordings/{recording_id}/export.csv",
        "/api/v1/recordings/{recording_id}/reanalyze",
        "/api/v1/recordings/{recording_id}/scenes/{number}/keyframe.jpg",
        "/api/v1/scenes",
        "/api/v1/health",
    ]:
        assert path in paths


def test_the_web_process_does_not_load_torch() -> None:
    import subprocess
    import sys

    code = "import sys, app.main, app.web.views, app.api.routes.stream; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_the_worker_reads_a_recording_as_the_cli_does(
    client: TestClient, worker: WorkerProcess, tmp_path: Path
) -> None:
    """Uploads get the same engine as `groupmood analyze`, two-sided smoothing of each track
    included: the stored frames equal the CLI's JSON, face by face."""
    import json

    from app.cli import main

    video = VIDEOS / "WolfgangLanger_Pexels.mp4"
    rid = upload(client, video)["id"]
    assert wait_for(client, rid, {"done", "failed"}, timeout=240)["status"] == "done"
    stored = client.get(f"/api/v1/recordings/{rid}/export.json").json()
    out = tmp_path / "cli.json"
    assert main(["analyze", str(video), "--json", str(out), "--quiet"]) == 0
    engine = json.loads(out.read_text())
    assert stored["frames"] == engine["frames"]
    assert stored["scenes"] == [{k: s[k] for k in stored["scenes"][0]} for s in engine["scenes"]]
    assert stored["video"] == engine["video"]
