"""Site adaptation with a real worker process, a real database and a real video of real faces: a
site whose staff read faces their own way gets its own model, used for its uploads; shuffled labels
register nothing; the job survives SIGKILL of its worker; cancel; one at a time; too few labels."""

from __future__ import annotations

import io
import signal
import time
from pathlib import Path
from typing import Any
from urllib.parse import quote

import torch
from fastapi.testclient import TestClient

from tests.conftest import VIDEOS
from tests.service.adapt_site import PARENT, SiteVideo, add_recording, label, shuffled
from tests.service.conftest import WorkerProcess, upload, wait_for

SITE = "Hall 2"
SITE_URL = f"/api/v1/sites/{quote(SITE)}"
MODEL = "site-hall-2"
ENDED = {"done", "failed", "cancelled"}


def adapt(client: TestClient, site_url: str = SITE_URL, parent: str = PARENT) -> dict[str, Any]:
    response = client.post(f"{site_url}/adaptations", json={"parent": parent})
    assert response.status_code == 202, response.text
    return response.json()  # type: ignore[no-any-return]


def wait_adaptation(
    client: TestClient, aid: int, until: Any = lambda a: a["status"] in ENDED, timeout: float = 120
) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"/api/v1/adaptations/{aid}").json()
        if until(body):
            return body  # type: ignore[no-any-return]
        if time.monotonic() > deadline:
            raise AssertionError(f"adaptation {aid} stayed {body['status']}: {body}")
        time.sleep(0.02)


def running(body: dict[str, Any]) -> bool:
    assert body["status"] not in ENDED, body  # it must still be running when the test acts on it
    return body["status"] == "running"


def test_a_site_whose_staff_read_faces_their_way_gets_its_own_model_for_its_uploads(
    client: TestClient, hall: SiteVideo, worker: WorkerProcess
) -> None:
    rid = add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    label(client, rid, hall.labels)
    queued = adapt(client)
    assert queued["status"] == "queued" and queued["parent"] == PARENT and queued["site"] == SITE
    done = wait_adaptation(client, queued["id"])
    assert done["status"] == "done", done
    result = done["result"]
    assert result["won"] and done["model"] == MODEL and result["registered"] == MODEL
    assert result["adapted"]["balanced_valence"] > result["parent"]["balanced_valence"]
    assert result["labels"] == len(hall.labels) and result["people"] == len(hall.labels) // 2
    assert any(f"registered as {MODEL}" in line for line in done["log"]), done["log"]

    models = {m["name"]: m for m in client.get("/api/v1/models").json()["data"]}
    assert models[MODEL]["kind"] == "adapted" and models[MODEL]["site"] == SITE
    assert models[MODEL]["parent"] == PARENT and models[MODEL]["score"]["won"]
    exported = client.get(f"/api/v1/models/{MODEL}/file")
    assert exported.status_code == 200
    assert torch.load(io.BytesIO(exported.content), weights_only=True)["format"] == "groupmood.adapter/1"

    assert client.put(f"{SITE_URL}/model", json={"model": MODEL}).json()["model"] == MODEL
    rec = upload(client, VIDEOS / "single_face.mp4", site=SITE)  # names no model: the site's
    assert rec["settings"]["model"] == MODEL
    named = upload(client, VIDEOS / "single_face.mp4", site=SITE, model="minixception-ft", title="named")
    assert named["settings"]["model"] == "minixception-ft"  # one that names a model keeps it
    analysed = wait_for(client, rec["id"], {"done", "failed"})
    assert analysed["status"] == "done", analysed
    (analysis,) = client.get(f"/api/v1/recordings/{rec['id']}/analyses?frame_emotions=false").json()["data"]
    assert analysis["settings"]["model"] == MODEL

    refused = client.delete(f"/api/v1/models/{MODEL}")
    assert refused.status_code == 409 and SITE in refused.json()["detail"]  # the site's default stays
    assert client.get(f"/api/v1/models/{MODEL}").json()["used_by"] == [SITE]
    assert client.put(f"{SITE_URL}/model", json={"model": None}).json()["model"] is None
    assert client.delete(f"/api/v1/models/{MODEL}").status_code == 204
    assert client.get(f"/api/v1/models/{MODEL}").status_code == 404


def test_shuffled_labels_register_nothing(client: TestClient, hall: SiteVideo, worker: WorkerProcess) -> None:
    rid = add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    label(client, rid, shuffled(hall.probs))
    done = wait_adaptation(client, adapt(client)["id"])
    assert done["status"] == "done", done
    assert not done["result"]["won"] and done["model"] is None and done["result"]["registered"] is None
    assert "nothing was registered" in done["result"]["reason"]
    assert MODEL not in {m["name"] for m in client.get("/api/v1/models").json()["data"]}


def running_on_a_worker(client: TestClient, data_dir: Path, hall: SiteVideo) -> tuple[WorkerProcess, int]:
    """A worker that runs an adaptation of the site's consistent labels (seen running)."""
    rid = add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    label(client, rid, hall.labels)
    worker = WorkerProcess(data_dir).start()
    aid = adapt(client)["id"]
    wait_adaptation(client, aid, running)
    return worker, aid


def finished_on_another(client: TestClient, data_dir: Path, aid: int) -> tuple[WorkerProcess, dict[str, Any]]:
    worker = WorkerProcess(data_dir).start()
    try:
        return worker, wait_adaptation(client, aid)
    finally:
        worker.stop()


def test_an_adaptation_survives_sigkill_of_its_worker(client: TestClient, data_dir: Path, hall: SiteVideo) -> None:
    first, aid = running_on_a_worker(client, data_dir, hall)
    assert first.kill(signal.SIGKILL) == -signal.SIGKILL
    assert client.get(f"/api/v1/adaptations/{aid}").json()["status"] == "running"  # nobody knows yet
    second, done = finished_on_another(client, data_dir, aid)
    assert done["status"] == "done" and done["attempt"] == 2 and done["model"] == MODEL, done
    assert sum("attempt 1 on worker" in line for line in done["log"]) == 1
    assert sum("attempt 2 on worker" in line for line in done["log"]) == 1
    assert f"adaptation {aid}: its worker is gone; re-queued" in second.log.read_text()


def test_a_stopping_worker_hands_its_adaptation_back(client: TestClient, data_dir: Path, hall: SiteVideo) -> None:
    first, aid = running_on_a_worker(client, data_dir, hall)
    assert first.kill(signal.SIGTERM) == 0  # a clean exit
    back = client.get(f"/api/v1/adaptations/{aid}").json()
    assert back["status"] == "queued" and back["attempt"] == 1 and "back to the queue" in back["log"][-1], back
    _, done = finished_on_another(client, data_dir, aid)
    assert done["status"] == "done" and done["attempt"] == 2, done  # the stop counted no attempt of its own


def test_cancel_one_at_a_time_and_too_few_labels(client: TestClient, data_dir: Path, hall: SiteVideo) -> None:
    rid = add_recording(client, site=SITE, video=hall.video, probs=hall.probs)
    label(client, rid, hall.labels)
    first = adapt(client)  # no worker yet: it waits in the queue
    again = client.post(f"{SITE_URL}/adaptations", json={"parent": PARENT})
    assert again.status_code == 409 and f"adaptation {first['id']}" in again.json()["detail"]
    cancelled = client.post(f"/api/v1/adaptations/{first['id']}/cancel")
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
    assert client.post(f"/api/v1/adaptations/{first['id']}/cancel").status_code == 409

    few = add_recording(client, site="Foyer", video=hall.video, probs=hall.probs, title="foyer")
    label(client, few, hall.labels[:4])
    short = adapt(client, "/api/v1/sites/Foyer")
    second = adapt(client)  # the site may be adapted again once the first is cancelled
    worker = WorkerProcess(data_dir).start()
    try:
        wait_adaptation(client, second["id"], running)
        stop = client.post(f"/api/v1/adaptations/{second['id']}/cancel")
        assert stop.status_code == 200 and stop.json()["status"] == "cancelled"
        seen = wait_adaptation(client, second["id"], lambda a: any("cancelled:" in line for line in a["log"]))
        failed = wait_adaptation(client, short["id"])
    finally:
        worker.stop()
    assert seen["status"] == "cancelled" and seen["model"] is None and seen["result"] is None
    assert client.get(f"/api/v1/models/{MODEL}").status_code == 404  # nothing registered
    assert client.get(f"/api/v1/adaptations/{first['id']}").json()["attempt"] == 0  # never ran
    assert failed["status"] == "failed" and "label" in failed["error"], failed
    names = [a["id"] for a in client.get(f"{SITE_URL}/adaptations").json()["data"]]
    assert names == [second["id"], first["id"]]  # newest first
