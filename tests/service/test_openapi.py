"""The OpenAPI document tells the truth: a bounded schemathesis run against the app, with a done
recording in its database, finds no server error and no response that breaks the document."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import checks
from schemathesis.specs.openapi import checks as openapi_checks

from app.db import repository as repo
from app.db.models import RecordingStatus
from app.main import create_app
from app.settings import Settings
from tests.service.serve_process import multipart

#: examples per operation: 17 operations x 25 examples stay well under a minute
EXAMPLES = 25
CHECKS = [
    checks.not_a_server_error,
    openapi_checks.status_code_conformance,
    openapi_checks.content_type_conformance,
    openapi_checks.response_headers_conformance,
    openapi_checks.response_schema_conformance,
]


def _seed(app: Any) -> None:
    """One finished recording (id 1, one scene) and one queued, so reads have something to return."""
    with app.state.sessions() as session:
        rec = repo.create_recording(
            session, title="seed", kind="upload", status=RecordingStatus.DONE, site="Hall", robot="r1", settings={}
        )
        rec.frames, rec.fps, rec.width, rec.height, rec.expected_frames = 2, 15.0, 64, 48, 2
        face = {"x": 1.0, "y": 2.0, "w": 10.0, "h": 12.0, "score": 0.9, "track": 1, "label": "happy"}
        face |= {"valence": "positive", "probs": {"angry": 0, "disgust": 0, "fear": 0, "happy": 1}}
        face["probs"] |= {"sad": 0, "surprise": 0, "neutral": 0}
        rows = [
            {"number": n, "time_s": n / 15, "file": None, "emotion": "positive", "scene": 1, "faces": [face]}
            for n in (1, 2)
        ]
        repo.upsert_frames(session, recording_id=rec.id, rows=rows)
        mix = {"positive": 2, "neutral": 0, "negative": 0, "none": 0}
        scene = {"number": 1, "start_frame": 1, "end_frame": 2, "emotion": "positive", "key_frame": 1}
        scene |= {"keyframe_path": None, "people": 1, "mix": mix, "start_s": 0.0, "end_s": 0.07}
        repo.replace_scenes(session, recording_id=rec.id, rows=[scene])
        repo.create_job(session, recording=rec, settings={})
        session.commit()


@pytest.fixture
def app(tmp_path: Path) -> Iterator[Any]:
    """An app on its own database, its connections closed after the test (schemathesis calls it
    without running its shutdown)."""
    app = create_app(Settings(data_dir=tmp_path / "data"))
    yield app
    app.state.engine.dispose()


def _operations(app: Any) -> list[Any]:
    _seed(app)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app).include(path_regex="^/api/v1/")
    return [result.ok() for result in schema.get_all_operations()]


def test_every_answer_matches_the_document(app: Any) -> None:
    """Each operation of /api/v1 with EXAMPLES generated requests (derandomized: the same every run)."""
    failures: dict[str, str] = {}
    operations = _operations(app)
    assert len(operations) >= 14
    for operation in operations:

        @given(case=operation.as_strategy())
        @settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
        def call(case: Any) -> None:
            case.call_and_validate(checks=CHECKS)

        try:
            call()
        except Exception as exc:  # every failing operation is reported, not only the first
            failures[operation.label] = str(exc)[:2000]
    assert failures == {}


def test_the_document_describes_the_upload_body_and_the_real_error_schema(app: Any) -> None:
    doc = app.openapi()
    upload = doc["paths"]["/api/v1/recordings"]["post"]
    form = upload["requestBody"]["content"]["multipart/form-data"]["schema"]
    assert form["required"] == ["file"] and form["properties"]["file"]["format"] == "binary"
    assert {"400", "408", "413", "415", "422"} <= set(upload["responses"])
    assert {"404", "409"} <= set(doc["paths"]["/api/v1/recordings/{recording_id}/export.json"]["get"]["responses"])
    schemas = doc["components"]["schemas"]
    assert schemas["ValidationMessage"]["properties"]["detail"]["type"] == "string"
    assert "HTTPValidationError" not in schemas  # FastAPI's default, which the answers do not follow
    created = schemas["RecordingPublic"]["properties"]["created_at"]
    assert created["format"] == "date-time"


def test_a_real_upload_matches_the_documented_body(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    body, ctype = multipart("clip.mp4", b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 100, {"beta": "12"})
    with TestClient(create_app(Settings(data_dir=tmp_path / "data"))) as client:
        answer = client.post("/api/v1/recordings", content=body, headers={"Content-Type": ctype})
    assert answer.status_code == 201 and answer.json()["settings"] == {"beta": 12, "method": "default"}
