"""Contract gaps schemathesis found: refusals of schema-valid requests are documented 4xx, a 405
names every method of its path, and a number field takes no true/false."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text

from app.db.session import make_engine
from app.settings import Settings
from tests.conftest import VIDEOS
from tests.service.conftest import upload
from tests.service.serve_process import multipart


def _responses(client: TestClient, path: str, method: str) -> dict:  # type: ignore[type-arg]
    return client.get("/openapi.json").json()["paths"][path][method]["responses"]  # type: ignore[no-any-return]


def test_an_empty_file_and_an_unknown_model_are_documented_422s_of_the_upload(client: TestClient) -> None:
    body, ctype = multipart("empty.mp4", b"")
    empty = client.post("/api/v1/recordings", content=body, headers={"Content-Type": ctype})
    assert empty.status_code == 422 and empty.json()["detail"] == "the uploaded file is empty"
    described = _responses(client, "/api/v1/recordings", "post")["422"]["description"]
    assert "the file is empty" in described and "not a bundled or registered name" in described
    reanalyse = _responses(client, "/api/v1/recordings/{recording_id}/reanalyze", "post")["422"]["description"]
    assert "not a bundled or registered name" in reanalyse


def test_a_timeline_ending_before_it_starts_is_a_documented_422(client: TestClient) -> None:
    assert (
        "end is before start"
        in _responses(client, "/api/v1/recordings/{recording_id}/timeline", "get")["422"]["description"]
    )
    rid = upload(client, VIDEOS / "single_face.mp4")["id"]
    r = client.get(f"/api/v1/recordings/{rid}/timeline", params={"start": 20, "end": 10})
    assert r.status_code == 422 and r.json()["detail"] == "end (10) is before start (20)"


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("PUT", "/api/v1/recordings/1", "DELETE, GET, PATCH"),
        ("PATCH", "/api/v1/recordings", "GET, POST"),
        ("GET", "/api/v1/recordings/1/reanalyze", "POST"),
        ("DELETE", "/api/v1/recordings/1/frames", "GET"),
    ],
)
def test_a_405_names_every_method_of_its_path(client: TestClient, method: str, path: str, allow: str) -> None:
    r = client.request(method, path)
    assert r.status_code == 405 and r.headers["allow"] == allow


@pytest.mark.parametrize("field", ["smooth_change_penalty", "smooth_tau_s", "beta"])
def test_a_number_field_takes_no_true_or_false(client: TestClient, data_dir: Path, field: str) -> None:
    rid = upload(client, VIDEOS / "single_face.mp4")["id"]
    engine = make_engine(Settings(data_dir=data_dir).db_url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE recording SET status = 'done' WHERE id = :id"), {"id": rid})
    engine.dispose()
    r = client.post(f"/api/v1/recordings/{rid}/reanalyze", json={field: False})
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith(field)
    assert client.post(f"/api/v1/recordings/{rid}/reanalyze", json={field: 1}).status_code == 202
