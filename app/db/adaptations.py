"""Sites and their adaptations: the reads and writes of ``/api/v1/sites``, ``/api/v1/adaptations``
and the adaptation job (the ledger's claim, beat and reap are in :mod:`app.db.repository`, shared
with analysis jobs)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.db import repository as repo
from app.db.models import Adaptation, JobStatus, LabelRow, Recording, Site, utcnow
from app.pipeline.labels import FACE_MATCH_IOU, match_box
from app.pipeline.models import ModelError, check_model_name
from app.pipeline.people import PeopleBuilder

log = logging.getLogger("groupmood.sites")

Box = tuple[int, int, int, int]


def site_by_name(session: Session, *, name: str) -> Site | None:
    return session.scalar(select(Site).where(Site.name == name))


def site_default_model(session: Session, *, site: str | None, method: str | None, registry: Path) -> str | None:
    """The model a new recording of ``site`` that names none is read with: the site's default, when
    it has one that is still registered (None: the engine's default). The paper's method keeps its own."""
    if not site or not site.strip() or method == "paper":
        return None
    row = site_by_name(session, name=site.strip())
    if row is None or row.model is None:
        return None
    try:
        return check_model_name(row.model, registry)
    except ModelError:
        log.warning("site %r: its default model %r is no longer registered; the default is used", row.name, row.model)
        return None


def sites_using_model(session: Session, *, model: str) -> list[Site]:
    """The sites whose default model is ``model`` (alone, or as a member of an ensemble a+b)."""
    sites = session.scalars(select(Site).where(Site.model.is_not(None)).order_by(Site.name))
    return [s for s in sites if s.model is not None and model in s.model.split("+")]


#: an adaptation not yet finished: a site has at most one
ACTIVE = (JobStatus.QUEUED, JobStatus.RUNNING)


def create_adaptation(session: Session, *, site: Site, parent: str) -> Adaptation | None:
    """A queued adaptation of ``site``; None when one is already queued or running for it.

    The site's row is written first (a no-op update): PostgreSQL locks it and SQLite the database,
    so two requests at once cannot both find none active and both queue one."""
    session.execute(update(Site).where(Site.id == site.id).values(name=Site.name))
    if active_adaptation(session, site_id=site.id) is not None:
        return None
    row = Adaptation(site_id=site.id, parent=parent, status=JobStatus.QUEUED, log="")
    session.add(row)
    session.flush()
    return row


def active_adaptation(session: Session, *, site_id: int) -> Adaptation | None:
    query = select(Adaptation).where(Adaptation.site_id == site_id, Adaptation.status.in_(ACTIVE))
    return session.scalar(query.order_by(Adaptation.id.desc()).limit(1))


def adaptations(session: Session, *, site_id: int, limit: int = 50) -> list[Adaptation]:
    """Newest first."""
    query = select(Adaptation).where(Adaptation.site_id == site_id).order_by(Adaptation.id.desc()).limit(limit)
    return list(session.scalars(query))


def get_adaptation(session: Session, *, adaptation_id: int) -> Adaptation | None:
    return session.get(Adaptation, adaptation_id)


def cancel_adaptation(session: Session, *, adaptation_id: int) -> bool:
    """Cancelled if queued or running (the job sees it between its steps); False when it had ended."""
    result = session.execute(
        update(Adaptation)
        .where(Adaptation.id == adaptation_id, Adaptation.status.in_(ACTIVE))
        .values(status=JobStatus.CANCELLED, finished_at=utcnow())
    )
    return int(result.rowcount) == 1  # type: ignore[attr-defined]


def site_recordings(session: Session, *, site_id: int) -> list[Recording]:
    """The site's recordings that count (not excluded), oldest first."""
    query = select(Recording).where(Recording.site_id == site_id, Recording.excluded.is_(False))
    return list(session.scalars(query.order_by(Recording.id)).unique())


def face_labels(session: Session, *, recording_ids: Sequence[int]) -> list[LabelRow]:
    """The face labels (with a box) of these recordings, by recording then as given."""
    if not recording_ids:
        return []
    query = select(LabelRow).where(
        LabelRow.recording_id.in_(list(recording_ids)), LabelRow.kind == "face", LabelRow.box_x.is_not(None)
    )
    return list(session.scalars(query.order_by(LabelRow.recording_id, LabelRow.id)))


# ---- the faces of a site: every stored face, and the labelled ones with their person -----------


@dataclass(frozen=True, slots=True)
class StoredFace:
    """A face the latest analysis of a recording found (the shape of ``app.training.pick.FaceRow``)."""

    recording_id: int
    frame: int
    time_s: float | None
    box: Box
    #: the face's track when the track is a person (it lasts: app/pipeline/people.py), else None
    person: int | None
    scene: int | None
    probs: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class LabelledFace:
    """A face label of a site's recording, with the person whose analysed face its box overlaps."""

    recording_id: int
    frame: int
    box: Box
    label: str
    person: int | None


def recording_faces(session: Session, *, recording_id: int) -> list[StoredFace]:
    """Every face of the recording's stored frames, in frame order, each with its person."""
    builder = PeopleBuilder()
    found: list[tuple[int, float | None, Box, int | None, int, tuple[float, ...]]] = []
    for frame, scene in repo.iter_results(session, recording_id=recording_id):
        builder.add(frame, scene)
        for face in frame.faces:
            b = face.box
            box = (int(round(b.x)), int(round(b.y)), int(round(b.w)), int(round(b.h)))
            found.append((frame.number, frame.time_s, box, face.track, scene, face.probs))
    people = {p.track for p in builder.people()}
    return [
        StoredFace(recording_id, number, time_s, box, track if track in people else None, scene or None, probs)
        for number, time_s, box, track, scene, probs in found
    ]


def person_at(faces: Sequence[StoredFace], box: Box) -> int | None:
    """The person of the face (of one frame's ``faces``) that ``box`` overlaps as a face label does."""
    i = match_box(box, [f.box for f in faces], FACE_MATCH_IOU)
    return None if i is None else faces[i].person


def labelled_faces(session: Session, recording: Recording, faces: Sequence[StoredFace]) -> list[LabelledFace]:
    """The recording's face labels, each matched to the person of the analysed face it names
    (``faces``: the recording's, from :func:`recording_faces`); a face no analysis found is nobody."""
    by_frame: dict[int, list[StoredFace]] = {}
    for f in faces:
        by_frame.setdefault(f.frame, []).append(f)
    out = []
    for row in face_labels(session, recording_ids=[recording.id]):
        box = repo.staff_label(row).box
        assert box is not None  # face_labels() takes only labels with a box
        person = person_at(by_frame.get(row.frame_start, []), box)
        out.append(LabelledFace(recording.id, row.frame_start, box, row.label, person))
    return out
