"""Pydantic v2 schemas of the REST API: a family per entity."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field

Emotion = Literal["positive", "neutral", "negative"]


def _utc(value: datetime) -> datetime:
    """The database keeps naive UTC; answers carry the offset (``+00:00``)."""
    return value.replace(tzinfo=UTC) if value.tzinfo is None else value


#: a time in an answer: ISO 8601 with its UTC offset
UtcDatetime = Annotated[datetime, AfterValidator(_utc)]


class Message(BaseModel):
    """Every error: one line that names the thing and the fix."""

    detail: str


class FieldError(BaseModel):
    loc: list[str | int] = Field(description="where: body, query or path, then the field")
    msg: str


class ValidationMessage(Message):
    """A 422: ``detail`` is the first problem as one line, ``errors`` lists them all."""

    errors: list[FieldError] = Field(default_factory=list)


_ERRORS = {
    400: "the request body is malformed (multipart boundary, part headers, cut short)",
    404: "no such recording, scene or frame",
    408: "the upload stalled before its end and was cut",
    409: "the recording is not in a state that allows this (not done yet, running, no stored video)",
    413: "the upload is larger than GROUPMOOD_MAX_UPLOAD_MB",
    415: "not multipart/form-data, or the file is not a video",
    422: "a parameter or field is invalid (out of range, unknown value, too long)",
}


def error_responses(*codes: int, reasons: dict[int, str] | None = None) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the errors a route gives, each with the schema it really has;
    ``reasons`` names a route's own cases of a code (a request the schema allows but the route refuses)."""
    why = reasons or {}
    return {
        code: {
            "model": ValidationMessage if code == 422 else Message,
            "description": _ERRORS[code] + (f"; {why[code]}" if code in why else ""),
        }
        for code in codes
    }


def _not_a_bool(value: Any) -> Any:
    """A number field takes numbers (and, in a form, their text), never true/false as 1/0."""
    if isinstance(value, bool):
        raise ValueError("a number, not true or false")
    return value


Number = Annotated[float | None, BeforeValidator(_not_a_bool)]


class AnalysisSettings(BaseModel):
    """Engine settings of a job; unset values take the method's defaults."""

    model_config = ConfigDict(extra="forbid")

    beta: int | None = Field(None, ge=1, le=1000, description="frames per block for scene detection")
    detector: Literal["yunet", "haar"] | None = None
    fusion: Literal["predominant", "area", "mean"] | None = None
    method: Literal["default", "paper"] = "default"
    model: str | None = Field(
        None,
        max_length=200,
        description="faceapi-ft+minixception-ft (default), faceapi-ft, minixception-ft, minixception, faceapi, "
        "a registered name, or names joined by + (an ensemble)",
    )
    smooth_tau_s: Number = Field(
        None,
        ge=0,
        le=30,
        description="seconds over which each person's readings are smoothed (default 2; 0: off; "
        "the paper's method never smooths)",
    )
    smooth_change_penalty: Number = Field(
        None,
        ge=0,
        le=100,
        description="evidence a change of a person's valence needs before the smoothing restarts there "
        "(default 8; higher: fewer, later changes; 0: smooth across changes)",
    )


class JobPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    status: str
    attempt: int
    progress: float
    error: str | None
    created_at: UtcDatetime
    started_at: UtcDatetime | None
    finished_at: UtcDatetime | None


class RecordingPublic(BaseModel):
    id: int
    title: str
    kind: str
    status: str
    site: str | None
    robot: str | None
    original_name: str
    settings: dict[str, Any]
    frames: int
    fps: float | None
    width: int
    height: int
    duration_s: float | None
    decode_errors: int
    expected_frames: int | None = Field(None, description="frames the file announces (None: it announces none)")
    decode_warning: str | None = Field(None, description="set when the recording was not read whole")
    emotion: Emotion | None
    error: str | None
    progress: float
    scenes: int
    created_at: UtcDatetime
    finished_at: UtcDatetime | None
    job: JobPublic | None


class RecordingsPublic(BaseModel):
    data: list[RecordingPublic]
    count: int


class FacePublic(BaseModel):
    x: float
    y: float
    w: float
    h: float
    score: float
    track: int | None
    label: str
    valence: Emotion
    probs: dict[str, float]
    reliability: float | None = Field(None, description="how far the reading can be trusted, 0-1")


class FramePublic(BaseModel):
    number: int
    time_s: float | None
    file: str | None
    emotion: Emotion | None
    scene: int
    faces: list[FacePublic]
    biggest_area: float = Field(0.0, description="area of the biggest detected face, judged or not (px²)")
    confidence: float | None = Field(None, description="how sure the frame emotion is, 0-1")


class FramesPublic(BaseModel):
    data: list[FramePublic]
    count: int


class SceneBand(BaseModel):
    number: int
    start_frame: int
    end_frame: int
    emotion: Emotion | None


class BlockMaxima(BaseModel):
    """Algorithm 1's blocks of β frames in the window: each block's biggest face (blocks with none left out)."""

    beta: int
    frame: list[int]
    area: list[float]


class TimelineCompare(BaseModel):
    id: int
    emotions: dict[str, list[int]]
    scenes: list[dict[str, Any]]


class TimelinePublic(BaseModel):
    """Bins i = 0..bins-1 cover frames bin_start[i]..bin_end[i]; the lists are parallel."""

    recording: int
    frames: int = Field(description="frames analysed so far")
    start: int
    end: int
    beta: int
    bin_frames: int = Field(description="frames per bin (16 or a multiple of it when zoomed out)")
    bins: int
    bin_start: list[int]
    bin_end: list[int]
    frame_count: list[int]
    emotions: dict[str, list[int]] = Field(description="frames per emotion: positive, neutral, negative, none")
    faces: dict[str, list[int]] = Field(description="faces per label, summed over the bin's frames")
    biggest_area: list[float]
    biggest_frame: list[int | None]
    scenes: list[SceneBand]
    blocks: BlockMaxima | None = Field(description="present when the window holds no more blocks than bins")
    compare: TimelineCompare | None


class ScenePublic(BaseModel):
    number: int
    start_frame: int
    end_frame: int
    emotion: Emotion | None
    key_frame: int
    people: int
    mix: dict[str, int]
    start_s: float | None
    end_s: float | None
    keyframe_url: str | None


class ScenesPublic(BaseModel):
    data: list[ScenePublic]
    count: int


class AnalysisPublic(BaseModel):
    """One finished analysis of a recording (the newest is the one the other endpoints show)."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    created_at: UtcDatetime
    settings: dict[str, Any]
    emotion: Emotion | None
    frame_emotions: list[Emotion | None]
    scenes: list[dict[str, Any]]


class AnalysesPublic(BaseModel):
    data: list[AnalysisPublic]
    count: int


class SceneHistoryItem(ScenePublic):
    recording_id: int
    recording_title: str
    site: str | None
    recorded_at: UtcDatetime


class SceneHistoryPublic(BaseModel):
    data: list[SceneHistoryItem]
    count: int


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    database: bool
    queue: bool
    worker: bool
    detail: dict[str, str]
