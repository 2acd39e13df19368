"""frames packed per chunk (frame_chunk) instead of one JSON row per frame (frame)

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-13 18:40:00

Existing frames are moved: each recording's rows are packed into chunks of 512 frames (the format
of ``app/db/chunks.py``), then the ``frame`` table is dropped. A frame's scene number is no longer
stored: it comes from the scene table. Downgrade unpacks the chunks back into rows.
"""

import json
from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

FRAME_COLUMNS = "number, time_s, file, emotion, biggest_area, faces"


def _chunk_table() -> sa.Table:
    return sa.table(
        "frame_chunk",
        *(sa.column(c) for c in ("recording_id", "chunk", "first_frame", "last_frame", "frame_count", "face_count")),
        sa.column("files", sa.JSON()),
        *(sa.column(c, sa.LargeBinary()) for c in ("bins", "frames", "faces")),
    )


def _pack_rows(rows: list[dict[str, Any]], recording_id: int, chunk: int) -> dict[str, Any]:
    from app.db import chunks

    packed = chunks.pack([chunks.result_from_document(r) for r in rows])
    return {
        "recording_id": recording_id,
        "chunk": chunk,
        "first_frame": int(packed.frames["number"][0]),
        "last_frame": int(packed.frames["number"][-1]),
        "frame_count": len(packed),
        "face_count": len(packed.faces),
        "files": list(packed.files) if packed.files else None,
        "bins": chunks.summarise(packed, chunk).tobytes(),
        "frames": packed.frames.tobytes(),
        "faces": packed.faces.tobytes(),
    }


def _move_frames_into_chunks() -> None:
    from app.db.chunks import FRAMES_PER_CHUNK

    bind = op.get_bind()
    table = _chunk_table()
    recordings = [r for (r,) in bind.execute(sa.text("SELECT DISTINCT recording_id FROM frame"))]
    for rid in recordings:
        rows = bind.execute(
            sa.text(f"SELECT {FRAME_COLUMNS} FROM frame WHERE recording_id = :rid ORDER BY number"), {"rid": rid}
        )
        batch: list[dict[str, Any]] = []
        current = None
        for number, time_s, file, emotion, area, faces in rows:
            chunk = (number - 1) // FRAMES_PER_CHUNK
            if current is not None and chunk != current and batch:
                bind.execute(table.insert(), [_pack_rows(batch, rid, current)])
                batch = []
            current = chunk
            if isinstance(faces, str):
                faces = json.loads(faces)
            batch.append(
                {
                    "number": number,
                    "time_s": time_s,
                    "file": file,
                    "emotion": emotion,
                    "biggest_area": area,
                    "faces": faces,
                }
            )
        if batch and current is not None:
            bind.execute(table.insert(), [_pack_rows(batch, rid, current)])


def upgrade() -> None:
    op.create_table(
        "frame_chunk",
        sa.Column("recording_id", sa.Integer(), nullable=False),
        sa.Column("chunk", sa.Integer(), nullable=False),
        sa.Column("first_frame", sa.Integer(), nullable=False),
        sa.Column("last_frame", sa.Integer(), nullable=False),
        sa.Column("frame_count", sa.Integer(), nullable=False),
        sa.Column("face_count", sa.Integer(), nullable=False),
        sa.Column("files", sa.JSON(), nullable=True),
        sa.Column("bins", sa.LargeBinary(), nullable=False),
        sa.Column("frames", sa.LargeBinary(), nullable=False),
        sa.Column("faces", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["recording_id"], ["recording.id"], name=op.f("fk_frame_chunk_recording_id_recording"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("recording_id", "chunk", name=op.f("pk_frame_chunk")),
    )
    _move_frames_into_chunks()
    op.drop_table("frame")


def downgrade() -> None:
    from app.db import chunks
    from app.db.chunks import frame_result
    from app.pipeline.export import face_document

    op.create_table(
        "frame",
        sa.Column("recording_id", sa.Integer(), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("time_s", sa.Float(), nullable=True),
        sa.Column("file", sa.String(length=300), nullable=True),
        sa.Column("emotion", sa.String(length=10), nullable=True),
        sa.Column("scene", sa.Integer(), nullable=False),
        sa.Column("biggest_area", sa.Float(), nullable=False),
        sa.Column("faces", sa.JSON(), nullable=False),
        sa.ForeignKeyConstraint(
            ["recording_id"], ["recording.id"], name=op.f("fk_frame_recording_id_recording"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("recording_id", "number", name=op.f("pk_frame")),
    )
    bind = op.get_bind()
    frame = sa.table(
        "frame",
        *(sa.column(c) for c in ("recording_id", "number", "time_s", "file", "emotion", "scene", "biggest_area")),
        sa.column("faces", sa.JSON()),
    )
    scenes: dict[int, list[tuple[int, int, int]]] = {}
    for rid, number, start, end in bind.execute(
        sa.text("SELECT recording_id, number, start_frame, end_frame FROM scene")
    ):
        scenes.setdefault(rid, []).append((number, start, end))
    for rid, frames_blob, faces_blob, files in bind.execute(
        sa.text("SELECT recording_id, frames, faces, files FROM frame_chunk ORDER BY recording_id, chunk")
    ):
        if isinstance(files, str):
            files = json.loads(files)
        packed = chunks.unpack(frames_blob, faces_blob, files)
        spans = sorted(scenes.get(rid, []), key=lambda s: s[1])
        numbers = chunks.scene_numbers(packed.frames["number"], spans).tolist()
        rows = []
        for i in range(len(packed)):
            r = frame_result(packed, i)
            rows.append(
                {
                    "recording_id": rid,
                    "number": r.number,
                    "time_s": r.time_s,
                    "file": r.file,
                    "emotion": None if r.emotion is None else str(r.emotion),
                    "scene": numbers[i],
                    "biggest_area": r.biggest_face_area,
                    "faces": [face_document(f) for f in r.faces],
                }
            )
        if rows:
            bind.execute(frame.insert(), rows)
    op.drop_table("frame_chunk")
