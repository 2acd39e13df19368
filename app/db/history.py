"""History queries: the scenes of many recordings, each recording counted with its latest analysis.

A recording's ``scene`` rows are those of its latest finished analysis (a re-analysis replaces them
in the transaction that adds its ``analysis`` row), so the method and model a scene was read with
are those of the recording's newest ``analysis`` row; a live stream still running has none yet and
counts with the settings it started with. Recordings marked ``excluded`` (test streams, rehearsals)
are left out unless asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from app.db.models import AnalysisRow, Recording, SceneRow, Site


@dataclass(frozen=True, slots=True)
class HistoryFilter:
    site: str | None = None
    start: datetime | None = None
    end: datetime | None = None
    emotion: str | None = None
    method: str | None = None
    model: str | None = None
    #: True: excluded recordings count too
    excluded: bool = False


@dataclass(frozen=True, slots=True)
class HistoryScene:
    scene: SceneRow
    recording: Recording
    #: the analysis the scene comes from (None: a live stream not finished yet)
    analysis_id: int | None
    method: str
    model: str
    #: finished analyses of the recording (more than 1: re-analysed, counted with the latest)
    analyses: int


def _latest() -> Any:
    """Per recording: its newest analysis id and how many analyses it has."""
    return (
        select(
            AnalysisRow.recording_id.label("rid"),
            func.max(AnalysisRow.id).label("aid"),
            func.count(AnalysisRow.id).label("n"),
        )
        .group_by(AnalysisRow.recording_id)
        .subquery()
    )


def _setting(key: str, default: str) -> Any:
    return func.coalesce(AnalysisRow.settings[key].as_string(), Recording.settings[key].as_string(), default)


method_expr = _setting("method", "default")
model_expr = _setting("model", "")


def _query(f: HistoryFilter, *columns: Any, ignore: tuple[str, ...] = ()) -> Select[Any]:
    """Scenes joined to their recording and latest analysis, filtered (``ignore``: filters left off)."""
    latest = _latest()
    query = (
        select(*columns, latest.c.aid, method_expr, model_expr, func.coalesce(latest.c.n, 0))
        .select_from(SceneRow)
        .join(Recording, SceneRow.recording_id == Recording.id)
        .outerjoin(latest, latest.c.rid == Recording.id)
        .outerjoin(AnalysisRow, AnalysisRow.id == latest.c.aid)
    )
    if f.site:
        query = query.join(Site, Recording.site_id == Site.id).where(Site.name == f.site)
    if f.start:
        query = query.where(Recording.created_at >= f.start)
    if f.end:
        query = query.where(Recording.created_at < f.end)
    if f.emotion and "emotion" not in ignore:
        query = query.where(SceneRow.emotion == f.emotion)
    if f.method and "method" not in ignore:
        query = query.where(method_expr == f.method)
    if f.model and "model" not in ignore:
        query = query.where(model_expr == f.model)
    if not f.excluded and "excluded" not in ignore:
        query = query.where(Recording.excluded.is_(False))
    return query


def scenes(session: Session, f: HistoryFilter, *, offset: int = 0, limit: int = 500) -> tuple[list[HistoryScene], int]:
    """The scenes, newest recording first, and how many match in all."""
    query = _query(f, SceneRow, Recording)
    count = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.execute(
        query.order_by(Recording.created_at.desc(), SceneRow.recording_id.desc(), SceneRow.number)
        .offset(offset)
        .limit(limit)
    )
    return [HistoryScene(s, r, aid, method, model, n) for s, r, aid, method, model, n in rows.unique()], count


@dataclass(frozen=True, slots=True)
class SceneFact:
    """What the aggregates need of one scene (no key frame path, no ORM object)."""

    recording_id: int
    recorded_at: datetime
    site: str | None
    emotion: str | None
    mix: dict[str, Any]
    people: int
    method: str
    model: str
    analyses: int


def facts(session: Session, f: HistoryFilter, *, ignore: tuple[str, ...] = ()) -> list[SceneFact]:
    """Every matching scene, lightly (for the day and site aggregates)."""
    columns = (SceneRow.recording_id, Recording.created_at, Site.name, SceneRow.emotion, SceneRow.mix, SceneRow.people)
    query = _query(f, *columns, ignore=ignore)
    if not f.site:
        query = query.outerjoin(Site, Recording.site_id == Site.id)
    rows = session.execute(query.order_by(Recording.created_at, SceneRow.recording_id, SceneRow.number))
    return [
        SceneFact(rid, at, site, emo, mix or {}, people, m, mo, n)
        for rid, at, site, emo, mix, people, _aid, m, mo, n in rows
    ]


def excluded_recordings(session: Session, f: HistoryFilter) -> int:
    """Recordings with scenes that the other filters would show but that are excluded."""
    query = _query(f, SceneRow.recording_id, ignore=("excluded",)).where(Recording.excluded.is_(True))
    return session.scalar(select(func.count(func.distinct(query.subquery().c.recording_id)))) or 0
