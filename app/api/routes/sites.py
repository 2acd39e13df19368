"""/api/v1/sites/{site}: the faces to label, the site's adaptations and its default model;
/api/v1/adaptations/{id}; and a face's crop (``/recordings/{id}/frames/{n}/crop``) for the label page.

Sites are named by name (URL-encoded). An adaptation is a worker job (app/worker/adapt_job.py): these
routes queue it, read it and cancel it; the worker writes it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, HTTPException, Query, Response, status
from fastapi import Path as PathParam
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import MAX_INT, FrameNumber, QueueDep, RecordingId, SessionDep, SettingsDep
from app.api.edge import private_image_headers
from app.api.frames import face_jpeg
from app.api.routing import ThreadedRoute
from app.api.schemas import UtcDatetime, error_responses
from app.db import adaptations as store
from app.db import repository as repo
from app.db.models import Adaptation, Recording, Site
from app.pipeline.models import DEFAULT_MODEL, ModelError, check_model_name
from app.pipeline.types import FaceBox
from app.worker.adapt_steps import parent_model

router = APIRouter(tags=["adaptation"], responses=error_responses(422), route_class=ThreadedRoute)

SiteName = Annotated[
    str, PathParam(min_length=1, max_length=200, description="the site's name, URL-encoded (as recordings name it)")
]
AdaptationId = Annotated[int, PathParam(ge=1, le=MAX_INT, description="the adaptation's id")]
#: most candidates one request lists (the label page asks for more as staff label them)
MAX_CANDIDATES = 500
#: the longest side of a face crop the label page gets, in pixels (a bigger face is scaled down)
CROP_MAX_PX = 256
SITE_404 = error_responses(404, 422, reasons={404: "no such site (the answer lists the known ones)"})


class Candidate(BaseModel):
    recording_id: int
    frame: int
    box: dict[str, int] = Field(description="x, y, w, h in the frame's pixels: a face label's box")
    person: int | None = Field(description="the person (face track) in the recording; None: a face seen once")
    scene: int | None
    height: int = Field(description="the face's height in pixels")
    uncertainty: float = Field(description="1 - the parent model's top probability: the least sure first")
    suggestion: str = Field(description="what the model reads (its top emotion)")
    crop_url: str = Field(description="the face's crop, a JPEG")


class ToLabel(BaseModel):
    site: str
    candidates: list[Candidate]
    counts: dict[str, int] = Field(description="the site's face labels by label")
    labelled: int = Field(description="face labels of the site's recordings (excluded ones left out)")


class SitePublic(BaseModel):
    name: str
    model: str | None = Field(description="the model of uploads and live streams that name none (None: the default)")
    recordings: int
    created_at: UtcDatetime


class SitesPublic(BaseModel):
    data: list[SitePublic]
    count: int


class SiteModel(BaseModel):
    """The site's default model: a bundled or registered name, or null for the engine's default."""

    model_config = ConfigDict(extra="forbid")
    model: str | None = Field(max_length=200)


class AdaptationCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    parent: str | None = Field(
        None, max_length=200, description=f"the model to adapt, by name (default {DEFAULT_MODEL})"
    )


class AdaptationPublic(BaseModel):
    id: int
    site: str
    parent: str
    status: str = Field(description="queued, running, done, failed or cancelled")
    progress: float
    attempt: int = Field(description="how many times a worker started it (a restarted worker counts again)")
    created_at: UtcDatetime
    started_at: UtcDatetime | None
    finished_at: UtcDatetime | None
    error: str | None = Field(description="why it failed, and what to do")
    log: list[str] = Field(description="its last lines")
    result: dict[str, Any] | None = Field(
        description="both cross-validated scores, the gain, won, reason, and the model registered (if it won)"
    )
    model: str | None = Field(description="the model it registered; None: it registered none")


class AdaptationsPublic(BaseModel):
    data: list[AdaptationPublic]
    count: int


def get_site(session: Any, name: str) -> Site:
    site = store.site_by_name(session, name=name)
    if site is None:
        known = ", ".join(repr(s.name) for s in repo.list_sites(session)) or "none yet"
        raise HTTPException(
            status.HTTP_404_NOT_FOUND,
            f"no site {name!r} (known: {known}); a site is named by the recordings uploaded or streamed with it",
        )
    return site


def adaptation_public(row: Adaptation) -> AdaptationPublic:
    return AdaptationPublic(
        id=row.id,
        site=row.site.name,
        parent=row.parent,
        status=row.status,
        progress=row.progress,
        attempt=row.attempt,
        created_at=row.created_at,
        started_at=row.started_at,
        finished_at=row.finished_at,
        error=row.error,
        log=row.log.splitlines() if row.log else [],
        result=row.result,
        model=row.model,
    )


def _site_public(session: Any, site: Site) -> SitePublic:
    recordings = len(store.site_recordings(session, site_id=site.id))
    return SitePublic(name=site.name, model=site.model, recordings=recordings, created_at=site.created_at)


def _has_video(rec: Recording) -> bool:
    return rec.kind == "upload" and bool(rec.source_path) and Path(rec.source_path).is_file()


def crop_url(recording_id: int, frame: int, box: tuple[int, int, int, int]) -> str:
    query = urlencode(dict(zip("xywh", box, strict=True)))
    return f"/api/v1/recordings/{recording_id}/frames/{frame}/crop?{query}"


@router.get("/sites", response_model=SitesPublic, summary="The sites, each with its default model")
def list_sites(session: SessionDep) -> Any:
    data = [_site_public(session, s) for s in repo.list_sites(session)]
    return SitesPublic(data=data, count=len(data))


@router.get(
    "/sites/{site}/to-label",
    response_model=ToLabel,
    summary="Faces of the site's recordings to label, those that help most first: the least certain, one a "
    "person-second, spread over people, scenes and face sizes; faces labelled already are left out",
    responses=SITE_404,
)
def to_label(
    site: SiteName,
    session: SessionDep,
    limit: Annotated[int, Query(ge=1, le=MAX_CANDIDATES, description="at most this many")] = 60,
) -> Any:
    row = get_site(session, site)
    from app.training.pick import FaceRow, pick  # numpy only; imported when first asked

    rows: list[FaceRow] = []
    labelled: list[tuple[int, int, int | None]] = []
    counts: dict[str, int] = {}
    for rec in store.site_recordings(session, site_id=row.id):
        faces = store.recording_faces(session, recording_id=rec.id)
        for lab in store.labelled_faces(session, rec, faces):
            labelled.append((lab.recording_id, lab.frame, lab.person))
            counts[lab.label] = counts.get(lab.label, 0) + 1
        if not _has_video(rec):  # no crop to show
            continue
        for f in faces:
            time_s = f.time_s if f.time_s is not None or not rec.fps else f.frame / rec.fps
            rows.append(FaceRow(rec.id, f.frame, time_s, f.box, f.person, f.scene, f.probs))
    picked = pick(rows, limit=limit, labelled=labelled, fps=None)
    candidates = [
        Candidate(
            recording_id=c.recording_id,
            frame=c.frame,
            box=dict(zip("xywh", c.box, strict=True)),
            person=c.person,
            scene=c.scene,
            height=c.height,
            uncertainty=c.uncertainty,
            suggestion=c.suggestion,
            crop_url=crop_url(c.recording_id, c.frame, c.box),
        )
        for c in picked
    ]
    return ToLabel(site=row.name, candidates=candidates, counts=counts, labelled=len(labelled))


def _parent(name: str, registry: Path) -> str:
    try:
        return parent_model(name, registry)
    except ModelError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"parent: {exc}") from None


@router.post(
    "/sites/{site}/adaptations",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=AdaptationPublic,
    summary="Adapt the parent model to the site's labelled faces (a worker job: poll GET /adaptations/{id}); "
    "a model named after the site is registered only if it beats the parent, cross-validated by person",
    responses=error_responses(
        404,
        409,
        422,
        reasons={
            404: "no such site",
            409: "an adaptation of the site is already queued or running",
            422: "also: the parent is not a bundled or registered model, or is itself an adaptation; "
            "the site has no labelled faces",
        },
    ),
)
def create_adaptation(
    site: SiteName, body: AdaptationCreate, session: SessionDep, settings: SettingsDep, queue: QueueDep
) -> Any:
    row = get_site(session, site)
    parent = _parent(body.parent or DEFAULT_MODEL, settings.registry)
    recordings = [r.id for r in store.site_recordings(session, site_id=row.id)]
    if not store.face_labels(session, recording_ids=recordings):
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"site {row.name!r} has no labelled faces: label some first (the site's label page, or "
            "GET /api/v1/sites/{site}/to-label and POST /api/v1/recordings/{id}/labels with kind face)",
        )
    created = store.create_adaptation(session, site=row, parent=parent)
    if created is None:
        active = store.active_adaptation(session, site_id=row.id)
        session.rollback()
        which = f" (adaptation {active.id}, {active.status})" if active is not None else ""
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"site {row.name!r} is being adapted already{which}: wait for it to end, or cancel it "
            "(POST /api/v1/adaptations/{id}/cancel)",
        )
    session.commit()
    queue.enqueue_adaptation(created.id)
    return adaptation_public(created)


@router.get(
    "/sites/{site}/adaptations",
    response_model=AdaptationsPublic,
    summary="The site's adaptations, newest first",
    responses=SITE_404,
)
def list_adaptations(site: SiteName, session: SessionDep) -> Any:
    row = get_site(session, site)
    data = [adaptation_public(a) for a in store.adaptations(session, site_id=row.id)]
    return AdaptationsPublic(data=data, count=len(data))


def _adaptation(session: Any, adaptation_id: int) -> Adaptation:
    row = store.get_adaptation(session, adaptation_id=adaptation_id)
    if row is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND,
            f"no adaptation {adaptation_id}: GET /api/v1/sites/{{site}}/adaptations lists a site's",
        )
    return row


ONE = error_responses(404, 422, reasons={404: "no such adaptation"})


@router.get(
    "/adaptations/{adaptation_id}",
    response_model=AdaptationPublic,
    summary="An adaptation: status, progress, log and result",
    responses=ONE,
)
def get_adaptation(adaptation_id: AdaptationId, session: SessionDep) -> Any:
    return adaptation_public(_adaptation(session, adaptation_id))


@router.post(
    "/adaptations/{adaptation_id}/cancel",
    response_model=AdaptationPublic,
    summary="Cancel a queued or running adaptation (a running one stops at its next step; nothing is registered)",
    responses=error_responses(404, 409, 422, reasons={404: "no such adaptation", 409: "it has ended already"}),
)
def cancel_adaptation(adaptation_id: AdaptationId, session: SessionDep) -> Any:
    row = _adaptation(session, adaptation_id)
    if not store.cancel_adaptation(session, adaptation_id=row.id):
        session.rollback()
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"adaptation {row.id} has ended ({row.status}): there is nothing to cancel"
        )
    session.commit()
    session.refresh(row)
    return adaptation_public(row)


@router.put(
    "/sites/{site}/model",
    response_model=SitePublic,
    summary="Set the site's default model: uploads and live streams of the site that name no model use it "
    "(null: the engine's default)",
    responses=error_responses(
        404, 422, reasons={404: "no such site", 422: "also: the model is not a bundled or registered name"}
    ),
)
def set_site_model(site: SiteName, body: SiteModel, session: SessionDep, settings: SettingsDep) -> Any:
    row = get_site(session, site)
    if body.model is not None:
        try:
            check_model_name(body.model, settings.registry)
        except ModelError as exc:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"model: {exc}") from None
    row.model = body.model
    session.commit()
    return _site_public(session, row)


# ---- a face's crop, for the label page ----------------------------------------------------------

Coordinate = Annotated[int, Query(ge=0, le=MAX_INT)]
Side = Annotated[int, Query(ge=1, le=MAX_INT)]


@router.get(
    "/recordings/{recording_id}/frames/{number}/crop",
    response_class=Response,
    summary=f"A face of a frame as a JPEG (the box x, y, w, h with a margin, at most {CROP_MAX_PX} px a side; "
    "blurred when the service blurs faces)",
    responses={
        200: {"content": {"image/jpeg": {}}},
        **error_responses(
            404, 422, reasons={404: "no such recording or frame, or no stored video", 422: "also: the box is outside"}
        ),
    },
)
def face_crop(
    recording_id: RecordingId,
    number: FrameNumber,
    x: Coordinate,
    y: Coordinate,
    w: Side,
    h: Side,
    session: SessionDep,
    settings: SettingsDep,
) -> Response:
    rec = repo.get_recording(session, recording_id=recording_id)
    if rec is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no recording {recording_id}")
    if not _has_video(rec):
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"recording {rec.id} keeps no video (live streams keep only their key frames)"
        )
    if rec.frames and number > rec.frames:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"recording {rec.id} has {rec.frames} frames, not {number}")
    if rec.width and rec.height and (x >= rec.width or y >= rec.height):
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"box ({x}, {y}, {w}, {h}) starts outside the {rec.width}x{rec.height} frame: "
            "take a face's box from GET .../to-label or the frame's faces",
        )
    box = FaceBox(x, y, w, h, 1.0)
    data = face_jpeg(Path(rec.source_path), number, box, blur=settings.blur_faces, max_px=CROP_MAX_PX)
    if data is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"frame {number} could not be decoded from the video")
    return Response(data, media_type="image/jpeg", headers=private_image_headers())
