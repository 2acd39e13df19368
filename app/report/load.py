"""A report's facts read from the database: a recording (its analysis document, as export.json
serves it, and its key frames), or the finished recordings of a site between two dates."""

from __future__ import annotations

import json
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy.orm import Session

from app.api.frame_docs import document_head, document_tail, stream_document
from app.api.views import keyframe_jpeg
from app.db import repository as repo
from app.db.models import Recording, RecordingStatus
from app.report.facts import Meta, RecordingFacts, SiteFacts, recording_facts, site_facts

#: a site report reads at most this many recordings (the newest); it says so when there were more
MAX_RECORDINGS = 500


class ReportError(LookupError):
    """What to report on is not there (no such recording, not analysed yet): the message says which."""


def meta_of(rec: Recording) -> Meta:
    return Meta(
        title=rec.title or f"recording {rec.id}",
        site=rec.site.name if rec.site else None,
        robot=rec.robot.name if rec.robot else None,
        recorded_at=rec.created_at.isoformat(),
        decode_errors=rec.decode_errors,
        recording_id=rec.id,
    )


def _document(session: Session, rec: Recording, *, frames: bool) -> dict[str, Any]:
    scenes = repo.scenes(session, recording_id=rec.id)
    spans = [(s.number, s.start_frame, s.end_frame) for s in scenes]
    tail = document_tail(rec, scenes, repo.people(session, recording_id=rec.id))
    parts = repo.iter_frames(session, recording_id=rec.id) if frames else iter(())
    return dict(json.loads(b"".join(stream_document(document_head(rec), tail, parts, spans))))


def recording(session: Session, recording_id: int, *, blur: bool) -> tuple[RecordingFacts, dict[int, bytes]]:
    rec = repo.get_recording(session, recording_id=recording_id)
    if rec is None:
        raise ReportError(f"there is no recording {recording_id}")
    if rec.status != RecordingStatus.DONE:
        raise ReportError(f"recording {recording_id} is {rec.status}: a report needs a finished analysis")
    facts = recording_facts(_document(session, rec, frames=True), meta_of(rec))
    keyframes = {}
    for row in repo.scenes(session, recording_id=rec.id):
        jpeg = keyframe_jpeg(session, row, blur=blur)
        if jpeg:
            keyframes[row.number] = jpeg
    return facts, keyframes


def site(session: Session, name: str, start: datetime | None, end: datetime | None) -> SiteFacts:
    """``end`` is a day: the recordings of that whole day count."""
    if not any(s.name == name for s in repo.list_sites(session)):
        known = ", ".join(sorted(s.name for s in repo.list_sites(session))) or "none yet"
        raise ReportError(f"there is no site {name!r} (sites: {known})")
    until = end + timedelta(days=1) if end else None
    rows, count = repo.list_recordings(
        session, site=name, status=RecordingStatus.DONE, start=start, end=until, limit=MAX_RECORDINGS
    )
    excluded = sum(1 for r in rows if r.excluded)
    rows = [r for r in reversed(rows) if not r.excluded]  # oldest first; test streams left out, as in History
    facts = [recording_facts(_document(session, r, frames=False), meta_of(r)) for r in rows]
    day = "%Y-%m-%d"
    report = site_facts(name, start.strftime(day) if start else None, end.strftime(day) if end else None, facts)
    if excluded:
        report.caveats.append(f"{excluded} recording{'s' if excluded > 1 else ''} excluded from history left out.")
    if count > MAX_RECORDINGS:
        report.caveats.append(f"Only the newest {MAX_RECORDINGS} of {count} recordings are in this report.")
    return report
