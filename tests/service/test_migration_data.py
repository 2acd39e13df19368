"""Every migration, both ways, on a populated database keeps every row a user had: on SQLite here,
on PostgreSQL when the service tests run on it (tests/service/backends.py; .ci/run does both)."""

from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path

from alembic.script import ScriptDirectory
from sqlalchemy import Engine, inspect, text

from app.db.migrate import alembic_config, downgrade, upgrade
from app.db.session import make_engine
from app.pipeline.types import EMOTIONS
from app.settings import Settings

RECORDINGS = 3
FRAMES = 25  # per recording
NOW = datetime(2026, 12, 17, 12, 0, 0)


def revisions() -> list[str]:
    """Every revision in migrations/versions, oldest first."""
    script = ScriptDirectory.from_config(alembic_config())
    return [r.revision for r in reversed(list(script.walk_revisions()))]


def _populate(engine: Engine) -> None:
    """Rows in every table of the first schema, as a user who analysed three recordings has them."""
    probs = dict(zip(EMOTIONS, (0.05, 0.05, 0.05, 0.6, 0.05, 0.1, 0.1), strict=True))
    face = {"x": 1, "y": 2, "w": 30, "h": 30, "score": 0.9, "probs": probs, "emotion": "happy", "valence": "positive"}
    with engine.begin() as conn:
        conn.execute(text("INSERT INTO site (id, name, created_at) VALUES (1, 'Museum', :t)"), {"t": NOW})
        conn.execute(text("INSERT INTO robot (id, name, created_at) VALUES (1, 'Pepper', :t)"), {"t": NOW})
        for rid in range(1, RECORDINGS + 1):
            conn.execute(
                text(
                    "INSERT INTO recording (id, title, kind, status, site_id, robot_id, original_name, source_path, "
                    "settings, frames, fps, width, height, decode_errors, emotion, created_at) VALUES (:id, :title, "
                    "'upload', 'done', 1, 1, 'v.mp4', '/data/uploads/v.mp4', '{}', :n, 30.0, 640, 360, 0, "
                    "'positive', :t)"
                ),
                {"id": rid, "title": f"tour {rid}", "n": FRAMES, "t": NOW},
            )
            conn.execute(
                text(
                    "INSERT INTO job (id, recording_id, status, attempt, progress, settings, created_at) "
                    "VALUES (:id, :id, 'done', 1, 1.0, '{}', :t)"
                ),
                {"id": rid, "t": NOW},
            )
            for number in range(1, FRAMES + 1):
                conn.execute(
                    text(
                        "INSERT INTO frame (recording_id, number, time_s, emotion, scene, biggest_area, faces) "
                        "VALUES (:rid, :n, :s, 'positive', :scene, 900.0, :faces)"
                    ),
                    {
                        "rid": rid,
                        "n": number,
                        "s": number / 30,
                        "scene": 1 + (number > 10),
                        "faces": json.dumps([face]),
                    },
                )
            for number, (start, end) in enumerate([(1, 10), (11, FRAMES)], 1):
                conn.execute(
                    text(
                        "INSERT INTO scene (recording_id, number, start_frame, end_frame, emotion, key_frame, "
                        "people, mix) VALUES (:rid, :n, :a, :b, 'positive', :a, 1, '{}')"
                    ),
                    {"rid": rid, "n": number, "a": start, "b": end},
                )


def _add_analyses(engine: Engine) -> None:
    with engine.begin() as conn:
        for rid in range(1, RECORDINGS + 1):
            conn.execute(
                text(
                    "INSERT INTO analysis (recording_id, created_at, settings, emotion, frame_emotions, scenes) "
                    "VALUES (:rid, :t, '{}', 'positive', '[]', '[]')"
                ),
                {"rid": rid, "t": NOW},
            )


def _rows(engine: Engine) -> dict[str, int]:
    """Rows per table a user has; frames counted as frames whether stored one per row or in chunks."""
    tables = set(inspect(engine).get_table_names()) - {"alembic_version", "worker"}
    with engine.connect() as conn:
        counts = {t: conn.execute(text(f'SELECT count(*) FROM "{t}"')).scalar_one() for t in sorted(tables)}
        if "frame_chunk" in counts:
            counts.pop("frame_chunk")
            counts["frame"] = conn.execute(text("SELECT coalesce(sum(frame_count), 0) FROM frame_chunk")).scalar_one()
    return counts


def _kept(before: dict[str, int], after: dict[str, int], step: str) -> None:
    common = set(before) & set(after)
    assert {t: after[t] for t in common} == {t: before[t] for t in common}, step
    assert before["recording"] == RECORDINGS and before["frame"] == RECORDINGS * FRAMES, step


def test_every_migration_both_ways_keeps_every_row_of_a_populated_database(tmp_path: Path) -> None:
    steps = revisions()
    assert steps[:5] == ["0001", "0002", "0003", "0004", "0005"], steps
    engine = make_engine(Settings(data_dir=tmp_path).db_url)
    try:
        upgrade(engine, steps[0])
        _populate(engine)
        counts = _rows(engine)
        for revision in steps[1:]:
            upgrade(engine, revision)
            after = _rows(engine)
            _kept(counts, after, f"upgrade to {revision}")
            if revision == "0002":
                _add_analyses(engine)
                after = _rows(engine)
            counts = after
        assert counts["analysis"] == RECORDINGS and counts["scene"] == 2 * RECORDINGS
        for revision in reversed(steps[:-1]):
            downgrade(engine, revision)
            after = _rows(engine)
            _kept(counts, after, f"downgrade to {revision}")
            counts = after
        assert counts["job"] == RECORDINGS and counts["scene"] == 2 * RECORDINGS
        upgrade(engine)  # and up again: all still there
        _kept(counts, _rows(engine), "upgrade to head again")
    finally:
        engine.dispose()


def test_foreign_keys_are_on_again_after_a_migration(tmp_path: Path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'fk.db'}")
    upgrade(engine, revisions()[0])
    upgrade(engine)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    engine.dispose()
