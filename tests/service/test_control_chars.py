"""NUL bytes and other control characters at the edge: the same 422 on SQLite and PostgreSQL (a NUL
was a 500 on PostgreSQL), and no upload left in uploads/ on any failure path."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from tests.conftest import VIDEOS
from tests.service.serve_process import multipart

VIDEO = VIDEOS / "single_face.mp4"


def _leftovers(data_dir: Path) -> list[str]:
    return sorted(p.name for p in (data_dir / "uploads").iterdir())


def _post(client: TestClient, filename: str = "v.mp4", **fields: str) -> tuple[int, dict]:  # type: ignore[type-arg]
    body, content_type = multipart(filename, VIDEO.read_bytes(), fields)
    r = client.post("/api/v1/recordings", content=body, headers={"Content-Type": content_type})
    return r.status_code, r.json()


@pytest.mark.parametrize(
    ("field", "value", "char"),
    [
        ("site", "Hall\x002", r"\x00"),
        ("robot", "\x00", r"\x00"),
        ("title", "Morning\x00tour", r"\x00"),
        ("title", "bell\x07", r"\x07"),
        ("topic", "/camera\x00", r"\x00"),
    ],
)
def test_a_control_character_in_a_form_field_is_422_and_leaves_no_file(
    client: TestClient, data_dir: Path, field: str, value: str, char: str
) -> None:
    status, body = _post(client, **{field: value})
    assert status == 422, body
    assert body["detail"] == f"{field} contains a control character ({char}); remove it"
    assert _leftovers(data_dir) == []
    assert client.get("/api/v1/recordings").json()["count"] == 0


def test_a_nul_in_the_file_name_is_422_and_leaves_no_file(client: TestClient, data_dir: Path) -> None:
    status, body = _post(client, filename="tour\x00.mp4")
    assert status == 422 and "the file name contains a control character (\\x00)" in body["detail"], body
    assert _leftovers(data_dir) == []


@pytest.mark.parametrize(
    "query",
    [
        "/api/v1/recordings?site=%00",
        "/api/v1/recordings?status=done%00",
        "/api/v1/scenes?site=a%00b",
        "/api/v1/recordings?%00=1",
        "/api/v1/scenes?site=%1b%5b2J",
    ],
)
def test_a_control_character_in_a_query_is_422(client: TestClient, query: str) -> None:
    r = client.get(query)
    assert r.status_code == 422 and "contains a control character" in r.json()["detail"], r.text


def test_names_with_ordinary_characters_still_work(client: TestClient, data_dir: Path) -> None:
    status, body = _post(client, filename="Führung – Saal 2.mp4", site="Musée d'Orsay", title="Tour «A»")
    assert status == 201, body
    assert body["site"] == "Musée d'Orsay" and body["title"] == "Tour «A»"
    assert client.get("/api/v1/recordings", params={"site": "Musée d'Orsay"}).json()["count"] == 1


def test_a_database_failure_after_the_file_is_stored_leaves_no_file(
    data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from app.api.routes import recordings

    def broken(*_args: object, **_kwargs: object) -> None:
        raise RuntimeError("the database went away")

    monkeypatch.setattr(recordings.repo, "create_recording", broken)
    with TestClient(create_app(Settings(data_dir=data_dir)), raise_server_exceptions=False) as client:
        status, body = _post(client)
    assert status == 500 and body == {"detail": "internal server error; see the server log"}
    assert _leftovers(data_dir) == []


def test_a_control_character_in_a_live_hello_is_an_error_message(client: TestClient) -> None:
    with client.websocket_connect("/api/v1/stream") as ws:
        ws.send_text('{"site": "Hall\\u00002"}')
        answer = ws.receive_json()
        closed = ws.receive()
    assert answer["type"] == "error" and "site contains a control character ('\\x00')" in answer["message"], answer
    assert closed["code"] == 1003
