"""Frames packed per chunk: exact round trips, exactly-once rewrites, bins, streamed exports, migration."""

from __future__ import annotations

import csv
import io
import json
import random
import sqlite3
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from app.db import chunks
from app.db import repository as repo
from app.db.migrate import alembic_config
from app.db.models import RecordingStatus
from app.db.session import make_engine, make_sessionmaker, session_scope
from app.pipeline.config import PipelineConfig
from app.pipeline.export import frame_document, write_csv, write_json
from app.pipeline.run import summarise
from app.pipeline.store import FrameStore
from app.pipeline.types import EMOTIONS, VALENCES, Face, FaceBox, FrameResult, SourceInfo
from app.worker import persist
from tests.service.conftest import make_client


def random_results(n: int, seed: int = 0, *, start: int = 1, empty_every: int = 7) -> list[FrameResult]:
    """Frames as the engine makes them: raw float64 readings, 0-4 faces, some without a track."""
    rng = random.Random(seed)
    out = []
    for number in range(start, start + n):
        faces = []
        for _ in range(0 if number % empty_every == 0 else rng.randint(1, 4)):
            raw = [rng.random() ** 3 for _ in EMOTIONS]
            probs = tuple(p / sum(raw) for p in raw)
            box = FaceBox(
                rng.uniform(-5, 600), rng.uniform(0, 400), rng.uniform(20, 200), rng.uniform(20, 200), rng.random()
            )
            track = rng.randint(1, 30) if rng.random() > 0.2 else None
            faces.append(Face(box, probs, track, rng.random() if rng.random() > 0.3 else None))
        emotion = rng.choice(VALENCES) if faces else None
        area = max((f.box.area for f in faces), default=0.0)
        out.append(
            FrameResult(number, (number - 1) / 15, None, tuple(faces), emotion, detected_area=area, confidence=0.5)
        )
    return out


@pytest.fixture
def sessions(tmp_path: Path) -> Iterator[sessionmaker[Session]]:
    from app.db.migrate import upgrade

    engine = make_engine(f"sqlite:///{tmp_path / 'g.db'}")
    upgrade(engine)
    yield make_sessionmaker(engine)
    engine.dispose()


def new_recording(sessions: sessionmaker[Session], **fields: object) -> int:
    with session_scope(sessions) as s:
        rec = repo.create_recording(
            s, title="t", kind="upload", status=RecordingStatus.RUNNING, site=None, settings={"beta": 10}
        )
        for k, v in fields.items():
            setattr(rec, k, v)
        return rec.id


def stored_documents(sessions: sessionmaker[Session], rid: int, **window: int) -> list[dict]:  # type: ignore[type-arg]
    from app.api.frame_docs import document_frames

    with sessions() as s:
        packed = repo.frames(s, recording_id=rid, **window)
        return [json.loads(t) for t in document_frames(packed, repo.scene_spans(s, recording_id=rid))]


def engine_documents(results: list[FrameResult]) -> list[dict]:  # type: ignore[type-arg]
    store = FrameStore()
    for r in results:
        store.append(r)
    return [json.loads(json.dumps(frame_document(f, 0))) for f in store]


def test_frames_come_back_exactly_as_the_engine_writes_them(sessions: sessionmaker[Session]) -> None:
    results = random_results(1300)
    rid = new_recording(sessions)
    with session_scope(sessions) as s:
        repo.upsert_frames(s, recording_id=rid, rows=results)
    assert stored_documents(sessions, rid) == engine_documents(results)
    assert stored_documents(sessions, rid, start=500, end=530) == engine_documents(results)[499:530]
    with sessions() as s:
        assert repo.frame_count(s, recording_id=rid) == 1300
        packed = repo.frames(s, recording_id=rid, start=9, end=9)
    from app.db.chunks import frame_result

    back = frame_result(packed, 0)
    assert back.confidence == 0.5 and back.biggest_face_area == results[8].biggest_face_area
    assert [f.reliability is None for f in back.faces] == [f.reliability is None for f in results[8].faces]


def test_a_rerun_or_resent_frame_replaces_never_duplicates(sessions: sessionmaker[Session]) -> None:
    rid = new_recording(sessions)
    first, second = random_results(700, seed=1), random_results(250, seed=2, start=450)
    with session_scope(sessions) as s:
        repo.upsert_frames(s, recording_id=rid, rows=first)
    with session_scope(sessions) as s:
        repo.upsert_frames(s, recording_id=rid, rows=second)
    docs = stored_documents(sessions, rid)
    assert [d["number"] for d in docs] == list(range(1, 701))
    assert docs == engine_documents(first[:449] + second + first[699:])


def test_frames_sent_out_of_order_are_stored_in_order() -> None:
    results = random_results(300, seed=7)
    merged = chunks.merge(chunks.pack(results[120:]), chunks.pack(results[:150]))
    whole = chunks.pack(results)
    assert merged.frames.tobytes() == whole.frames.tobytes() and merged.faces.tobytes() == whole.faces.tobytes()


def test_frames_written_as_a_stream_goes_give_the_same_chunks(sessions: sessionmaker[Session]) -> None:
    """The live path writes a few frames at a time; chunks fill up incrementally to the same bytes."""
    results = random_results(1100, seed=3)
    bulk, live = new_recording(sessions), new_recording(sessions)
    with session_scope(sessions) as s:
        repo.upsert_frames(s, recording_id=bulk, rows=results)
    for i in range(0, len(results), 15):
        with session_scope(sessions) as s:
            repo.upsert_frames(s, recording_id=live, rows=results[i : i + 15])
    with sqlite3.connect(str(sessions.kw["bind"].url.database)) as db:  # type: ignore[union-attr]
        rows = db.execute("select recording_id, chunk, bins, frames, faces from frame_chunk order by chunk").fetchall()
    by = {rid: [r[1:] for r in rows if r[0] == rid] for rid in (bulk, live)}
    assert len(by[bulk]) == 3 and by[bulk] == by[live]


def brute_bins(results: list[FrameResult], starts: list[int], ends: list[int]) -> dict[str, list]:  # type: ignore[type-arg]
    out: dict[str, list] = {"frame_count": [], "positive": [], "none": [], "happy": [], "area": [], "at": []}  # type: ignore[type-arg]
    for s, e in zip(starts, ends, strict=True):
        frames = results[s - 1 : e]
        out["frame_count"].append(len(frames))
        out["positive"].append(sum(f.emotion == "positive" for f in frames))
        out["none"].append(sum(f.emotion is None for f in frames))
        out["happy"].append(sum(face.label == "happy" for f in frames for face in f.faces))
        best = max((f.biggest_face_area for f in frames), default=0.0)
        out["area"].append(best)
        out["at"].append(next((f.number for f in frames if f.biggest_face_area == best), None) if best else None)
    return out


@pytest.mark.parametrize(
    ("start", "end", "bins"), [(None, None, 100), (1, 300, 1000), (333, 4021, 50), (4000, 5000, 37)]
)
def test_timeline_bins_sum_what_the_frames_say(
    sessions: sessionmaker[Session], start: int | None, end: int | None, bins: int
) -> None:
    from app.api.timeline import timeline

    results = random_results(5000, seed=4)
    rid = new_recording(sessions)
    with session_scope(sessions) as s:
        repo.upsert_frames(s, recording_id=rid, rows=results)
    with sessions() as s:
        rec = repo.get_recording(s, recording_id=rid)
        assert rec is not None
        t = timeline(s, rec, start=start, end=end, bins=bins)
    assert t["bins"] <= bins + 1 and t["bin_start"][0] <= (start or 1) and t["bin_end"][-1] >= (end or 5000)
    if t["bin_frames"] >= chunks.BIN_FRAMES:
        assert t["bin_frames"] % chunks.BIN_FRAMES == 0  # summed from the stored summaries
    brute = brute_bins(results, t["bin_start"], t["bin_end"])
    assert t["frame_count"] == brute["frame_count"]
    assert t["emotions"]["positive"] == brute["positive"] and t["emotions"]["none"] == brute["none"]
    assert t["faces"]["happy"] == brute["happy"]
    assert t["biggest_area"] == pytest.approx(brute["area"]) and t["biggest_frame"] == brute["at"]
    if t["blocks"] is not None:
        b = t["blocks"]["beta"]
        blocks = range((t["start"] - 1) // b, (t["end"] - 1) // b + 1)
        want = brute_bins(results, [k * b + 1 for k in blocks], [min(5000, (k + 1) * b) for k in blocks])
        assert t["blocks"]["frame"] == [f for f in want["at"] if f is not None]


@pytest.fixture
def done_recording(tmp_path: Path) -> Iterator[tuple[TestClient, int, Path]]:
    """A recording the worker's writer stored from raw results, and the engine's own files for it."""
    data = tmp_path / "data"
    with make_client(data) as client:
        sessions = client.app.state.sessions  # type: ignore[attr-defined]
        results = random_results(2100, seed=5)
        store = FrameStore()
        for r in results:
            store.append(r)
        config = PipelineConfig.for_method("default", beta=10)
        analysis = summarise(SourceInfo("visit.mp4", len(store), 15.0, 640, 480), config, store)
        write_json(analysis, tmp_path / "engine.json")
        write_csv(analysis, tmp_path / "engine.csv")
        rid = new_recording(sessions, original_name="visit.mp4")
        for i in range(0, len(results), 200):  # as the job runner flushes
            with session_scope(sessions) as s:
                persist.write_frames(s, recording_id=rid, rows=results[i : i + 200], frames=i + 200)
        with session_scope(sessions) as s:
            persist.write_analysis(s, recording_id=rid, analysis=analysis, keyframes={}, job_id=None)
        yield client, rid, tmp_path


def test_streamed_exports_equal_what_the_engine_writes(done_recording: tuple[TestClient, int, Path]) -> None:
    client, rid, tmp = done_recording
    with client.stream("GET", f"/api/v1/recordings/{rid}/export.json") as r:
        assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
        parts = list(r.iter_bytes())
    assert len(parts) > 2  # sent as it is read, not as one body
    assert json.loads(b"".join(parts)) == json.loads((tmp / "engine.json").read_text())
    body = client.get(f"/api/v1/recordings/{rid}/export.csv").content
    assert body == (tmp / "engine.csv").read_bytes()
    assert len(list(csv.reader(io.StringIO(body.decode())))) == 2101


def test_frames_api_window_single_frame_and_timeline(done_recording: tuple[TestClient, int, Path]) -> None:
    client, rid, tmp = done_recording
    engine = json.loads((tmp / "engine.json").read_text())["frames"]
    window = client.get(f"/api/v1/recordings/{rid}/frames", params={"start": 1000, "end": 1099}).json()
    assert window["count"] == 100 and [f["number"] for f in window["data"]] == list(range(1000, 1100))
    for got, want in zip(window["data"], engine[999:1099], strict=True):
        assert got["scene"] == want["scene"] and got["emotion"] == want["emotion"]
        assert got["faces"] == want["faces"] and got["confidence"] == want["confidence"]
    one = client.get(f"/api/v1/recordings/{rid}/frames/1500").json()
    assert one["confidence"] == 0.5
    assert one == client.get(f"/api/v1/recordings/{rid}/frames", params={"start": 1500, "end": 1500}).json()["data"][0]
    assert client.get(f"/api/v1/recordings/{rid}/frames/9999").status_code == 404
    assert len(client.get(f"/api/v1/recordings/{rid}/frames").json()["data"]) == 2100
    t = client.get(f"/api/v1/recordings/{rid}/timeline", params={"bins": 100}).json()
    assert t["frames"] == 2100 and t["bin_frames"] == 32 and sum(t["frame_count"]) == 2100
    assert [s["number"] for s in t["scenes"]] == [
        s["number"] for s in client.get(f"/api/v1/recordings/{rid}/scenes").json()["data"]
    ]
    zoomed = client.get(f"/api/v1/recordings/{rid}/timeline", params={"start": 100, "end": 199, "bins": 400}).json()
    assert zoomed["bin_frames"] == 1 and zoomed["bins"] == 100 and zoomed["blocks"]["beta"] == 10
    bad = client.get(f"/api/v1/recordings/{rid}/timeline", params={"start": 50, "end": 10})
    assert bad.status_code == 422 and "before start" in bad.json()["detail"]


def test_migration_packs_the_old_frame_rows(tmp_path: Path) -> None:
    from alembic import command

    from app.pipeline.export import face_document

    engine = make_engine(f"sqlite:///{tmp_path / 'old.db'}")
    cfg = alembic_config()
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "0002")
    # rows of the old schema knew no frame confidence and no face reliability
    results = [
        replace(r, confidence=None, faces=tuple(replace(f, reliability=None) for f in r.faces))
        for r in random_results(700, seed=6)
    ]
    with engine.begin() as conn:
        conn.exec_driver_sql(
            "insert into recording (id, title, kind, status, original_name, source_path, settings, frames, width,"
            " height, decode_errors, created_at) values (1, 't', 'upload', 'done', '', '', '{}', 700, 0, 0, 0, '2026')"
        )
        conn.exec_driver_sql(
            "insert into frame (recording_id, number, time_s, file, emotion, scene, biggest_area, faces)"
            " values (?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    1,
                    r.number,
                    r.time_s,
                    None,
                    None if r.emotion is None else str(r.emotion),
                    0,
                    r.biggest_face_area,
                    json.dumps([face_document(f) for f in r.faces]),
                )
                for r in results
            ],
        )
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "head")
    sessions = make_sessionmaker(engine)
    assert stored_documents(sessions, 1) == engine_documents(results)
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.downgrade(cfg, "0003")  # the revision before the chunks
    with engine.connect() as conn:
        assert conn.exec_driver_sql("select count(distinct number) from frame").scalar() == 700
    engine.dispose()
