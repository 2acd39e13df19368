"""/api/v1/compare: two analyses side by side (of one recording, or of two), for the compare page."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, status
from pydantic import BaseModel, Field

from app.api.compare import CompareError, compare, parse_pick
from app.api.deps import SessionDep
from app.api.routing import ThreadedRoute
from app.api.schemas import SharesPublic, UtcDatetime, error_responses

router = APIRouter(tags=["compare"], responses=error_responses(404, 422), route_class=ThreadedRoute)

Side = Annotated[str, Query(max_length=30, description="a recording id, or RECORDING:ANALYSIS (default: its latest)")]


class CompareScene(BaseModel):
    number: int
    start_frame: int
    end_frame: int
    start_s: float | None
    end_s: float | None
    emotion: str | None
    shares: SharesPublic = Field(description="label shares and interval only for the analysis shown now")


class CompareRecording(BaseModel):
    id: int
    title: str
    site: str | None
    created_at: UtcDatetime
    frames: int
    fps: float | None
    status: str


class CompareAnalysis(BaseModel):
    id: int
    created_at: UtcDatetime
    settings: dict[str, Any]
    emotion: str | None = None
    current: bool = False


class CompareSide(BaseModel):
    recording: CompareRecording
    analysis: CompareAnalysis
    analyses: list[CompareAnalysis] = Field(description="every analysis of the recording, newest first")
    length: float = Field(description="on the axis: seconds or frames")
    shares: SharesPublic = Field(description="label shares and interval only for the analysis shown now")
    scenes: list[CompareScene]
    counts: dict[str, list[int]] = Field(description="frames by valence in each bin of the common axis")


class ComparePublic(BaseModel):
    axis: str = Field(description="s (both recordings know their frame rate) or frame")
    bin_width: float
    bins: int
    sides: list[CompareSide]


@router.get(
    "/compare",
    response_model=ComparePublic,
    summary="Two analyses on one time axis: valence per bin, shares of each valence, scenes",
)
def get_compare(
    session: SessionDep,
    a: Side,
    b: Side,
    bins: Annotated[int, Query(ge=1, le=5000, description="bins of the common axis (about one per pixel)")] = 800,
) -> Any:
    try:
        picks = parse_pick(a, "a"), parse_pick(b, "b")
    except ValueError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from None
    try:
        return compare(session, *picks, bins=bins)
    except CompareError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
