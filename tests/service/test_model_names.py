"""A request names an emotion model by its registered name, never by a path into the server: a path
is refused with 422 naming the allowed names, the same for a file that exists and one that does not
(no file-existence oracle), and the file is never opened."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text

from app.db.session import make_engine
from app.settings import Settings
from tests.conftest import VIDEOS
from tests.service.conftest import upload

VIDEO = VIDEOS / "single_face.mp4"


def _fifo(tmp_path: Path) -> Path:
    fifo = tmp_path / "model.pt"
    os.mkfifo(fifo)
    return fifo


def _opened_for_reading(fifo: Path) -> bool:
    """Whether anyone holds the FIFO open for reading (a non-blocking writer gets ENXIO if not)."""
    try:
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as exc:
        assert exc.errno == errno.ENXIO
        return False
    os.close(fd)
    return True


def _post(client: TestClient, **fields: str) -> tuple[int, dict]:  # type: ignore[type-arg]
    with VIDEO.open("rb") as f:
        r = client.post("/api/v1/recordings", files={"file": (VIDEO.name, f, "video/mp4")}, data=fields)
    return r.status_code, r.json()


def _refused(status: int, body: dict, name: str) -> None:  # type: ignore[type-arg]
    assert status == 422, body
    assert f"unknown emotion model {name!r}" in body["detail"] and "faceapi-ft, minixception-ft" in body["detail"]
    assert "never a file" in body["detail"]


@pytest.mark.parametrize("path", ["/etc/passwd", "/nonexistent", "/dev/zero", "../session_secret", "x/../../y"])
def test_an_upload_naming_a_path_as_its_model_is_422_with_the_allowed_names(client: TestClient, path: str) -> None:
    status, body = _post(client, model=path)
    _refused(status, body, path)
    assert client.get("/api/v1/recordings").json()["count"] == 0
    assert [p.name for p in (client.app.state.settings.uploads_dir).iterdir()] == []  # type: ignore[attr-defined]


def test_a_model_path_is_never_opened(client: TestClient, tmp_path: Path) -> None:
    fifo = _fifo(tmp_path)
    status, body = _post(client, model=str(fifo))
    _refused(status, body, str(fifo))
    status, body = _post(client, model=f"minixception-ft+{fifo}")  # nor as a member of an ensemble
    _refused(status, body, str(fifo))
    assert not _opened_for_reading(fifo)


def test_bundled_and_registered_names_are_accepted(client: TestClient, data_dir: Path) -> None:
    (data_dir / "models").mkdir(parents=True)
    (data_dir / "models" / "museum.pt").write_bytes(b"a registered model")  # only looked up, not read here
    for name in ("minixception", "faceapi-ft+minixception-ft", "museum", "museum+faceapi-ft"):
        assert upload(client, VIDEO, model=name)["settings"]["model"] == name
    status, body = _post(client, model="elsewhere")
    _refused(status, body, "elsewhere")
    assert "museum" in body["detail"]  # the registered names are among the allowed ones


def test_the_registry_is_under_the_data_folder_not_the_working_directory(
    data_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("GROUPMOOD_MODELS_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "groupmood-data" / "models").mkdir(parents=True)
    (tmp_path / "groupmood-data" / "models" / "stray.pt").write_bytes(b"x")
    assert Settings(data_dir=data_dir).registry == data_dir / "models"
    from app.pipeline.models import models_dir

    monkeypatch.setenv("GROUPMOOD_DATA_DIR", str(data_dir))
    assert models_dir() == data_dir / "models"


def test_a_reanalysis_naming_a_path_is_422(client: TestClient, data_dir: Path, tmp_path: Path) -> None:
    rid = upload(client, VIDEO)["id"]
    engine = make_engine(Settings(data_dir=data_dir).db_url)
    with engine.begin() as conn:  # as if the worker had finished it
        conn.execute(text("UPDATE recording SET status = 'done' WHERE id = :id"), {"id": rid})
    engine.dispose()
    fifo = _fifo(tmp_path)
    for path in ("/etc/passwd", str(fifo)):
        r = client.post(f"/api/v1/recordings/{rid}/reanalyze", json={"model": path})
        _refused(r.status_code, r.json(), path)
    assert not _opened_for_reading(fifo)
    assert client.post(f"/api/v1/recordings/{rid}/reanalyze", json={"model": "minixception"}).status_code == 202


def test_a_live_hello_naming_a_path_is_an_error_message_and_a_clean_close(client: TestClient, tmp_path: Path) -> None:
    fifo = _fifo(tmp_path)
    for path in ("/etc/passwd", str(fifo)):
        with client.websocket_connect("/api/v1/stream") as ws:
            ws.send_text(f'{{"model": "{path}"}}')
            answer = ws.receive_json()
            closed = ws.receive()
        assert answer["type"] == "error" and f"unknown emotion model {path!r}" in answer["message"], answer
        assert closed["type"] == "websocket.close" and closed["code"] == 1003
    assert not _opened_for_reading(fifo)
