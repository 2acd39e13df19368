"""The site adaptation API without a worker, on a real database and a real video of real faces:
the faces to label and their crops, the site's default model, the models list, and the refusals
(each names the thing and the fix)."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from fastapi.testclient import TestClient

from app.pipeline import model_store
from app.pipeline.models import DEFAULT_MODEL
from tests.service.adapt_site import FRAMES_PER_PERSON, LABELLED, SIZE, SiteVideo, add_recording, label

SITE = "Hall"


class Fitted:
    """An adapter's figures as app.training.adapt.AdaptResult gives them (what registering reads)."""

    n_labels = 40
    W = np.eye(7, dtype=np.float32)
    b = np.zeros(7, dtype=np.float32)

    def figures(self) -> dict[str, Any]:
        score = {"balanced_valence": 0.9, "valence": 0.9, "emotion": None, "n": 40}
        return {"parent": score, "adapted": score, "gain": 0.1, "p_no_gain": 0.01, "won": True}


def test_the_faces_to_label_leave_out_the_labelled_people_and_their_crops_are_faces(
    client: TestClient, hall: SiteVideo
) -> None:
    rid = add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    labelled_people = 5
    label(client, rid, hall.labels[: labelled_people * len(LABELLED)])
    body = client.get("/api/v1/sites/Hall/to-label", params={"limit": 12}).json()
    assert body["site"] == SITE and body["labelled"] == labelled_people * len(LABELLED)
    assert sum(body["counts"].values()) == body["labelled"]
    candidates = body["candidates"]
    assert 0 < len(candidates) <= 12
    people = [c["person"] for c in candidates]
    assert len(set(people)) == len(people)  # one crop a person-second: a person here is on for 0.3 s
    assert not set(people) & set(range(labelled_people))  # the labelled people come last, not among these
    for c in candidates[:3]:
        assert c["recording_id"] == rid and c["suggestion"] and 0 <= c["uncertainty"] <= 1
        assert (c["frame"] - 1) // FRAMES_PER_PERSON == c["person"]
        crop = client.get(c["crop_url"])
        assert crop.status_code == 200 and crop.headers["content-type"] == "image/jpeg"
        image = cv2.imdecode(np.frombuffer(crop.content, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None and max(image.shape[:2]) <= SIZE


def test_a_face_crop_is_refused_outside_its_frame_and_recording(client: TestClient, hall: SiteVideo) -> None:
    rid = add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    outside = client.get(f"/api/v1/recordings/{rid}/frames/1/crop", params={"x": SIZE, "y": 0, "w": 10, "h": 10})
    assert outside.status_code == 422 and f"{SIZE}x{SIZE}" in outside.json()["detail"]
    beyond = client.get(f"/api/v1/recordings/{rid}/frames/100000/crop", params={"x": 0, "y": 0, "w": 9, "h": 9})
    assert beyond.status_code == 404 and "frames" in beyond.json()["detail"]
    assert client.get("/api/v1/recordings/999/frames/1/crop?x=0&y=0&w=9&h=9").status_code == 404
    assert client.get(f"/api/v1/recordings/{rid}/frames/1/crop?x=0&y=0&w=0&h=9").status_code == 422


def test_adaptations_are_refused_with_their_fix(client: TestClient, hall: SiteVideo) -> None:
    add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    unknown = client.post("/api/v1/sites/Nowhere/adaptations", json={})
    assert unknown.status_code == 404 and "'Hall'" in unknown.json()["detail"]  # names the known sites
    unlabelled = client.post("/api/v1/sites/Hall/adaptations", json={})
    assert unlabelled.status_code == 422 and "label" in unlabelled.json()["detail"]
    parent = client.post("/api/v1/sites/Hall/adaptations", json={"parent": "../models/x.pt"})
    assert parent.status_code == 422 and "never a file" in parent.json()["detail"]
    assert client.get("/api/v1/adaptations/12").status_code == 404
    assert client.post("/api/v1/adaptations/12/cancel").status_code == 404


def test_the_site_default_model_and_the_models_list(client: TestClient, hall: SiteVideo) -> None:
    registry = client.app.state.settings.registry  # type: ignore[attr-defined]
    model_store.register_adapter(registry, "site-hall", Fitted(), DEFAULT_MODEL, SITE, {"recordings": [1]})
    rid = add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    label(client, rid, hall.labels[:2])
    of_adapter = client.post("/api/v1/sites/Hall/adaptations", json={"parent": "site-hall"})
    assert of_adapter.status_code == 422 and f"adapt {DEFAULT_MODEL} instead" in of_adapter.json()["detail"]

    wrong = client.put("/api/v1/sites/Hall/model", json={"model": "nope"})
    assert wrong.status_code == 422 and "site-hall" in wrong.json()["detail"]  # names the choices
    assert client.put("/api/v1/sites/Hall/model", json={"model": "site-hall"}).json()["model"] == "site-hall"
    (site,) = client.get("/api/v1/sites").json()["data"]
    assert site == {**site, "name": SITE, "model": "site-hall", "recordings": 1}

    models = client.get("/api/v1/models").json()["data"]
    assert models[0]["name"] == DEFAULT_MODEL and models[0]["bundled"]
    adapted = models[-1]
    assert adapted["name"] == "site-hall" and adapted["kind"] == "adapted" and adapted["used_by"] == [SITE]
    assert client.get("/api/v1/models/faceapi-ft/file").status_code == 409  # bundled: nothing to export
    assert client.delete("/api/v1/models/faceapi-ft").status_code == 409  # bundled: stays
    assert client.delete("/api/v1/models/site-hall").status_code == 409  # the site's default: stays
    missing = client.get("/api/v1/models/nope")
    assert missing.status_code == 404 and "site-hall" in missing.json()["detail"]
    assert client.get("/api/v1/models/..%2F..%2Fetc").status_code in (404, 422)


def test_a_live_stream_that_names_no_model_takes_its_sites_default(client: TestClient, hall: SiteVideo) -> None:
    from types import SimpleNamespace

    from app.worker.hello import check_hello
    from app.worker.live_server import with_site_model

    state = client.app.state  # type: ignore[attr-defined]
    model_store.register_adapter(state.settings.registry, "site-hall", Fitted(), DEFAULT_MODEL, SITE, {})
    add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    assert client.put("/api/v1/sites/Hall/model", json={"model": "site-hall"}).status_code == 200
    ctx: Any = SimpleNamespace(sessions=state.sessions, settings=state.settings)
    registry = state.settings.registry
    assert with_site_model(ctx, check_hello({"site": SITE}, registry)).model == "site-hall"
    named = check_hello({"site": SITE, "model": "minixception-ft"}, registry)
    assert with_site_model(ctx, named).model == "minixception-ft"  # a stream that names one keeps it
    assert with_site_model(ctx, check_hello({"site": SITE, "method": "paper"}, registry)).model is None
    assert with_site_model(ctx, check_hello({"site": "Foyer"}, registry)).model is None  # no default there
