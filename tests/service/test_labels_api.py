"""Staff labels through the REST API on a real database: what is stored, replaced and refused; the
files `groupmood evaluate` reads (its own reader reads the exports); import back; and the labels go
with their recording."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from openpyxl import load_workbook

from app.db import repository as repo
from app.db.models import RecordingStatus
from app.pipeline.evaluate import read_labels
from app.pipeline.types import Valence
from tests.service.conftest import make_client, query

FRAMES = 120


@pytest.fixture
def client(data_dir: Path) -> Iterator[TestClient]:
    with make_client(data_dir) as c:
        yield c


@pytest.fixture
def rid(client: TestClient) -> int:
    """A finished recording of FRAMES frames (made as the web process makes one on upload)."""
    with client.app.state.sessions() as session:  # type: ignore[attr-defined]
        rec = repo.create_recording(
            session,
            title="walk",
            kind="upload",
            status=RecordingStatus.DONE,
            site="Hall",
            original_name="walk-1.mp4",
            settings={},
        )
        rec.frames = FRAMES
        session.commit()
        return rec.id


def post(client: TestClient, rid: int, **body: object) -> dict:  # type: ignore[type-arg]
    response = client.post(f"/api/v1/recordings/{rid}/labels", json=body)
    assert response.status_code == 201, response.text
    return response.json()  # type: ignore[no-any-return]


def some_labels(client: TestClient, rid: int) -> None:
    post(client, rid, kind="span", frame_start=10, frame_end=20, label="neutral", author="ann")
    post(client, rid, kind="frame", frame_start=15, label="happy", author="ann")  # wins over the span
    post(client, rid, kind="frame", frame_start=30, label="negative", author="bob")
    post(client, rid, kind="face", frame_start=15, box={"x": 40, "y": 20, "w": 30, "h": 36}, label="sad", author="ann")


#: what evaluate must read from the exports: the frame wins over its span; the face is no frame label
EXPECTED = {**dict.fromkeys(range(10, 21), Valence.NEUTRAL), 15: Valence.POSITIVE, 30: Valence.NEGATIVE}


def test_labels_are_stored_replaced_and_counted(client: TestClient, rid: int) -> None:
    some_labels(client, rid)
    again = post(client, rid, kind="frame", frame_start=30, label="fear", author="bob")
    assert again["replaced"] == 1 and again["valence"] == "negative"
    other = post(client, rid, kind="frame", frame_start=30, label="positive", author="cy")
    assert other["replaced"] == 0  # another person's label of the frame stays beside it
    moved = post(
        client, rid, kind="face", frame_start=15, box={"x": 42, "y": 21, "w": 30, "h": 35}, label="angry", author="ann"
    )
    assert moved["replaced"] == 1  # the same face (its box overlaps), relabelled
    apart = post(
        client, rid, kind="face", frame_start=15, box={"x": 200, "y": 20, "w": 30, "h": 36}, label="happy", author="ann"
    )
    assert apart["replaced"] == 0

    body = client.get(f"/api/v1/recordings/{rid}/labels").json()
    assert body["count"] == 6
    assert body["by_kind"] == {"frame": 3, "face": 2, "span": 1}
    assert body["by_label"]["angry"] == 1 and body["by_label"]["sad"] == 0 and body["by_label"]["fear"] == 1
    assert body["frames_labelled"] == 12
    face = next(lab for lab in body["data"] if lab["label"] == "angry")
    assert face["box"] == {"x": 42, "y": 21, "w": 30, "h": 35} and face["frame_end"] == 15

    assert client.delete(f"/api/v1/recordings/{rid}/labels/{face['id']}").status_code == 204
    assert client.delete(f"/api/v1/recordings/{rid}/labels/{face['id']}").status_code == 404
    assert client.get(f"/api/v1/recordings/{rid}/labels").json()["count"] == 5


@pytest.mark.parametrize(
    ("body", "says"),
    [
        ({"kind": "frame", "frame_start": FRAMES + 1, "label": "happy"}, f"has {FRAMES} frames"),
        ({"kind": "frame", "frame_start": 3, "frame_end": 5, "label": "happy"}, "is kind span"),
        ({"kind": "face", "frame_start": 3, "label": "happy"}, "needs the face's box"),
        ({"kind": "span", "frame_start": 9, "frame_end": 4, "label": "sad"}, "not before the first"),
        ({"kind": "frame", "frame_start": 3, "label": "joyful"}, "label"),
        ({"kind": "scene", "frame_start": 3, "label": "sad"}, "kind"),
    ],
)
def test_a_wrong_label_is_refused_with_the_reason(client: TestClient, rid: int, body: dict, says: str) -> None:  # type: ignore[type-arg]
    response = client.post(f"/api/v1/recordings/{rid}/labels", json=body)
    assert response.status_code == 422 and says in response.json()["detail"]
    assert client.get(f"/api/v1/recordings/{rid}/labels").json()["count"] == 0


def test_evaluate_reads_the_exports_and_they_import_back(client: TestClient, rid: int, tmp_path: Path) -> None:
    some_labels(client, rid)
    csv = client.get(f"/api/v1/recordings/{rid}/labels.csv")
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    assert csv.text.splitlines()[0] == "Frame,Emotion,Label,Kind,Span,X,Y,W,H,Author"
    xlsx = client.get(f"/api/v1/recordings/{rid}/labels.xlsx")
    (tmp_path / "labels.csv").write_bytes(csv.content)
    (tmp_path / "labels.xlsx").write_bytes(xlsx.content)
    # groupmood evaluate's reader, as `groupmood evaluate walk-1.mp4 labels.{csv,xlsx}` calls it
    assert read_labels(tmp_path / "labels.csv", Path("walk-1.mp4")) == EXPECTED
    assert read_labels(tmp_path / "labels.xlsx", Path("walk-1.mp4")) == EXPECTED
    assert load_workbook(tmp_path / "labels.xlsx").sheetnames == ["walk-1"]  # the sheet evaluate looks for

    for name, data in (("csv", csv.content), ("xlsx", xlsx.content)):
        response = client.post(f"/api/v1/recordings/{rid}/labels/import?replace=true", content=data)
        assert response.json() == {"added": 4, "replaced": 0, "removed": 4, "count": 4}, name
        assert client.get(f"/api/v1/recordings/{rid}/labels.csv").text == csv.text, name  # the same labels back
    again = client.post(f"/api/v1/recordings/{rid}/labels/import", content=csv.content).json()
    assert again == {"added": 4, "replaced": 4, "removed": 0, "count": 4}  # importing twice adds nothing


def test_a_plain_evaluate_file_imports_as_frame_labels(client: TestClient, rid: int) -> None:
    plain = b"Frame,Emotion\n1,positive\n2,\n3,negative\n"
    got = client.post(f"/api/v1/recordings/{rid}/labels/import?author=dee", content=plain).json()
    assert got["added"] == 2
    data = client.get(f"/api/v1/recordings/{rid}/labels").json()["data"]
    assert [(d["kind"], d["frame_start"], d["label"], d["author"]) for d in data] == [
        ("frame", 1, "positive", "dee"),
        ("frame", 3, "negative", "dee"),
    ]


@pytest.mark.parametrize(
    ("body", "says"),
    [
        (b"Frame,Emotion\n1,happy\n", "put the emotion in a Label column"),
        (b"Frame,Mood\n1,positive\n", "needs the columns Frame and Emotion"),
        (b"Frame,Emotion\nx,positive\n", "the labels file row 2: frame 'x' is not a number"),
        (b"Frame,Emotion\n500,positive\n", f"has {FRAMES} frames"),
        (b"Frame,Emotion,Label\n4,negative,happy\n", "is positive, but its Emotion says negative"),
        (b"Frame,Emotion,Label,Kind\n4,,sad,face\n", "needs its box in X, Y, W, H"),
        (b"PK\x03\x04 not really a workbook", "not a readable .xlsx file"),
        (b"", "empty"),
    ],
)
def test_a_wrong_file_is_refused_whole(client: TestClient, rid: int, body: bytes, says: str) -> None:
    post(client, rid, kind="frame", frame_start=1, label="sad")
    response = client.post(f"/api/v1/recordings/{rid}/labels/import?replace=true", content=body)
    assert response.status_code == 422 and says in response.json()["detail"], response.text
    assert "/uploads/" not in response.json()["detail"]  # the server's paths stay on the server
    assert client.get(f"/api/v1/recordings/{rid}/labels").json()["count"] == 1  # nothing removed


def test_labels_go_with_their_recording(client: TestClient, rid: int, data_dir: Path) -> None:
    some_labels(client, rid)
    assert client.get("/api/v1/recordings/999/labels").status_code == 404
    assert (
        client.post(
            "/api/v1/recordings/999/labels", json={"kind": "frame", "frame_start": 1, "label": "sad"}
        ).status_code
        == 404
    )
    empty = client.get(f"/api/v1/recordings/{rid}/agreement").json()
    assert empty["data"] == [] and empty["labels"] == 4 and empty["frames_labelled"] == 12  # no analysis yet
    assert client.delete(f"/api/v1/recordings/{rid}").status_code == 204
    assert query(data_dir, "SELECT count(*) FROM label") == [(0,)]
