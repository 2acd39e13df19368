"""Shares, people and the faces CSV through the REST API: on a real clip analysed by a real worker
(the people match the engine's own JSON), and on a recording of equal thirds written as the worker
writes it."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import cv2
import numpy as np
from fastapi.testclient import TestClient

from app.db import repository as repo
from app.db.models import RecordingStatus
from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.export import FACES_CSV_COLUMNS, analysis_document
from app.pipeline.run import analyze
from app.pipeline.sources import open_source
from app.worker import persist
from tests.conftest import VIDEOS
from tests.pipeline.test_shares import NEG, N, P, recording
from tests.service.conftest import WorkerProcess, make_client, upload, wait_for
from tests.service.test_privacy import faces_in


def test_people_and_the_faces_csv_of_a_real_clip_match_the_engine(
    client: TestClient, worker: WorkerProcess, data_dir: Path
) -> None:
    clip = VIDEOS / "single_face.mp4"
    created = upload(client, clip, site="Hall 2", robot="pepper", title="Morning tour")
    done = wait_for(client, created["id"], {"done", "failed"})
    assert done["status"] == "done", done
    rid = created["id"]
    config = PipelineConfig.for_method("default")
    detector, classifier = make_detector(config), make_classifier(config.model)
    engine = analysis_document(analyze(open_source(clip), config, detector, classifier))

    people = client.get(f"/api/v1/recordings/{rid}/people").json()
    assert people["count"] == len(engine["people"]) >= 1
    for got, want in zip(people["data"], engine["people"], strict=True):
        for key in ("track", "first_frame", "last_frame", "frames", "emotion", "mixed", "scenes"):
            assert got[key] == want[key], key
        assert got["shares"]["counts"] == want["shares"]["counts"]
        assert got["shares"]["label_counts"] == want["shares"]["label_counts"]
        assert got["key_face"]["frame"] == want["key_face"]["frame"]
        face = client.get(got["key_face"]["url"])
        assert face.status_code == 200 and face.headers["content-type"] == "image/jpeg"
        crop = cv2.imdecode(np.frombuffer(face.content, np.uint8), cv2.IMREAD_COLOR)
        assert crop is not None and crop.shape[0] >= got["key_face"]["h"]  # the face and a margin
    assert client.get(f"/api/v1/recordings/{rid}/people/999/face.jpg").status_code == 404
    url = people["data"][0]["key_face"]["url"]
    assert faces_in(client.get(url).content) == 1
    with make_client(data_dir, blur_faces=True) as private:  # privacy mode: the crop shows no face
        assert faces_in(private.get(url).content) == 0

    assert done["shares"]["counts"] == engine["video"]["shares"]["counts"]
    assert done["shares"]["with_face"] == sum(1 for f in engine["frames"] if f["emotion"])
    exported = client.get(f"/api/v1/recordings/{rid}/export.json").json()
    assert exported["people"] == [
        {**p, "key_face": {k: v for k, v in p["key_face"].items() if k != "url"}} for p in people["data"]
    ]

    answer = client.get(f"/api/v1/recordings/{rid}/faces.csv")
    assert answer.status_code == 200
    assert 'filename="faces_Hall-2_pepper_Morning-tour_default_' in answer.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(answer.text)))
    assert list(rows[0]) == list(FACES_CSV_COLUMNS)
    assert len(rows) == sum(len(f["faces"]) for f in engine["frames"])
    tracks = {str(f["track"]) for fr in engine["frames"] for f in fr["faces"] if f["track"] is not None}
    assert {r["person"] for r in rows if r["person"]} == tracks
    assert {p["track"] for p in engine["people"]} <= {int(t) for t in tracks}
    assert {(r["site"], r["robot"], r["recording"], r["method"]) for r in rows} == {
        ("Hall 2", "pepper", "Morning tour", "default")
    }
    by_frame = {f["number"]: f for f in engine["frames"]}
    first = rows[0]
    assert first["label"] == by_frame[int(first["frame"])]["faces"][0]["label"]


def test_a_recording_of_equal_thirds_is_mixed_in_every_answer(client: TestClient, tmp_path: Path) -> None:
    analysis = recording([P] * 30 + [N] * 30 + [NEG] * 30)
    with client.app.state.sessions() as session:  # type: ignore[attr-defined]
        rec = repo.create_recording(
            session, title="thirds", kind="upload", status=RecordingStatus.RUNNING, site="Hall 2", settings={}
        )
        session.flush()
        persist.write_frames(session, recording_id=rec.id, rows=list(analysis.frames))
        persist.write_analysis(session, recording_id=rec.id, analysis=analysis, keyframes={}, job_id=None)
        session.commit()
        rid = rec.id
    thirds = {"positive": 33.3, "neutral": 33.3, "negative": 33.3}
    got = client.get(f"/api/v1/recordings/{rid}").json()
    assert got["shares"]["percent"] == thirds and got["shares"]["mixed"] is True
    assert got["shares"]["counts"] == {"positive": 30, "neutral": 30, "negative": 30}
    assert got["shares"]["interval"]["n"] == 1
    scene = client.get(f"/api/v1/recordings/{rid}/scenes").json()["data"][0]
    assert scene["shares"]["percent"] == thirds and scene["shares"]["mixed"] is True
    assert scene["mix"] == {"positive": 30, "neutral": 30, "negative": 30, "none": 0}
    assert scene["shares"]["label_counts"]["happy"] == 30
    history = client.get("/api/v1/scenes", params={"site": "Hall 2"}).json()["data"]
    assert history[0]["shares"]["mixed"] is True
    people = client.get(f"/api/v1/recordings/{rid}/people").json()["data"]
    assert [(p["track"], p["frames"], p["mixed"]) for p in people] == [(1, 90, True)]
    assert people[0]["key_face"]["url"] is None  # no video kept: nothing to crop
    (site,) = [s for s in client.get("/api/v1/history").json()["sites"] if s["site"] == "Hall 2"]
    assert site["shares"]["percent"] == thirds and site["shares"]["mixed"] is True
    assert site["shares"]["interval"]["n"] == 1  # a site's interval counts its people too
    doc = client.get(f"/api/v1/recordings/{rid}/export.json").json()
    assert doc["video"]["shares"]["percent"] == thirds and doc["video"]["shares"]["mixed"] is True
    assert doc["people"][0]["shares"]["counts"] == {"positive": 30, "neutral": 30, "negative": 30}
