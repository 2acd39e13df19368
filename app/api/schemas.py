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
        description="faceapi-ft+minixception-ft+facerec-ft (default), faceapi-ft+minixception-ft, faceapi-ft, "
        "minixception-ft, minixception, faceapi, facerec-ft, a registered name, or names joined by + (an ensemble)",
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
    scene_rule: Literal["frames", "weighted"] | None = Field(
        None,
        description="how a scene's and the recording's emotion is read: frames (default, the paper's rule: "
        "each frame with a face once) or weighted (by confidence, polar frames 1.5x; the default before)",
    )


class IntervalPublic(BaseModel):
    """A 95% Wilson interval of each valence share (percent), over the span's people (not its frames)."""

    unit: Literal["people"] = "people"
    n: int = Field(description="people the interval counts (a person's frames are one observation)")
    level: float
    positive: list[float]
    neutral: list[float]
    negative: list[float]


class SharesPublic(BaseModel):
    """What a span (scene, recording, person, site, day) felt: valence shares of its frames with a face
    (each frame once), 7-label shares of its face readings, and whether it was mixed."""

    frames: int = Field(description="frames in the span")
    with_face: int = Field(description="frames with a face (an emotion): the valence shares count these")
    counts: dict[str, int] = Field(description="frames per valence: positive, neutral, negative")
    percent: dict[str, float] = Field(description="the counts as % of with_face (1 decimal)")
    predominant: Emotion | None = Field(description="the valence of most frames (the paper's rule)")
    mixed: bool = Field(description="top share under 50%, or within 10 points of the second")
    interval: IntervalPublic | None = Field(None, description="None: no people known (e.g. a person's own span)")
    faces: int = Field(description="face readings (a face in a frame): the label shares count these")
    label_counts: dict[str, int] = Field(description="face readings per label (7 labels)")
    label_percent: dict[str, float]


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
    shares: SharesPublic | None = Field(None, description="its scenes' shares together (None until done)")
    confidence: float | None = Field(None, description="how likely its emotion is right, 0-1 (calibrated)")
    low_confidence: bool = Field(False, description="confidence under 0.6: read with low confidence")
    created_at: UtcDatetime
    finished_at: UtcDatetime | None
    job: JobPublic | None
    version: str = Field(
        "0",
        description="changes with every analysis; picture URLs carry it (?v=), so a cached picture of an "
        "earlier analysis is never shown for this one",
    )
    excluded: bool = Field(False, description="left out of history and site comparisons (a test stream)")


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
    confidence: float | None = Field(None, description="how likely the frame emotion is right, 0-1 (calibrated)")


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
    shares: SharesPublic | None = None
    confidence: float | None = Field(None, description="how likely its emotion is right, 0-1 (calibrated)")
    low_confidence: bool = Field(False, description="confidence under 0.6: read with low confidence")
    start_s: float | None
    end_s: float | None
    keyframe_url: str | None


class ScenesPublic(BaseModel):
    data: list[ScenePublic]
    count: int


class KeyFacePublic(BaseModel):
    """Where a person's face was biggest: frame and box (px); ``url`` the crop as a JPEG (blurred
    when the service blurs faces), None when the recording keeps no video."""

    frame: int
    x: float
    y: float
    w: float
    h: float
    url: str | None = None


class PersonPublic(BaseModel):
    """A face track that lasts (seen in 3 frames or more): one person."""

    track: int
    first_frame: int
    last_frame: int
    start_s: float | None
    end_s: float | None
    frames: int = Field(description="frames the person is seen in")
    face_px: list[float] = Field(description="smallest and biggest face height (px)")
    emotion: Emotion | None = Field(description="the valence of most of their frames")
    mixed: bool
    shares: SharesPublic
    scenes: list[int]
    key_face: KeyFacePublic
    reliability: float | None = Field(None, description="mean reliability of their readings, 0-1")


class PeoplePublic(BaseModel):
    data: list[PersonPublic]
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
    method: str = Field("default", description="the method of the analysis the scene comes from")
    model: str = Field("", description="the emotion model of that analysis")
    analysis_id: int | None = Field(None, description="that analysis: the recording's latest (None: a live stream)")
    analyses: int = Field(0, description="finished analyses of the recording; only the latest counts")
    excluded: bool = Field(False, description="the recording is left out of history")


class SceneHistoryPublic(BaseModel):
    data: list[SceneHistoryItem]
    count: int


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    database: bool
    queue: bool
    worker: bool
    detail: dict[str, str]


class RecordingPatch(BaseModel):
    """What PATCH /recordings/{id} may change."""

    model_config = ConfigDict(extra="forbid")

    excluded: bool | None = Field(None, description="true: leave the recording out of history (a test stream)")


class MethodCount(BaseModel):
    method: str
    model: str
    scenes: int
    recordings: int


class SceneInterval(BaseModel):
    """A 95% Wilson interval of each scene share (percent), over the group's scenes."""

    unit: Literal["scenes"] = "scenes"
    n: int = Field(description="scenes the interval counts (each scene, a group met, is one observation)")
    level: float
    positive: list[float]
    neutral: list[float]
    negative: list[float]
    none: list[float]


class HistoryGroup(BaseModel):
    """The scenes of a day or a site: counts and % of scenes per emotion (``none``: no face), with an
    interval over scenes; ``shares``: their frames' valence shares together, interval over people."""

    scenes: int
    recordings: int
    counts: dict[str, int]
    percent: dict[str, float]
    interval: SceneInterval
    shares: SharesPublic
    methods: list[MethodCount] = Field(description="the methods and models of the analyses counted here")


class HistoryDay(HistoryGroup):
    day: str = Field(description="the recordings' day (UTC), YYYY-MM-DD")


class HistorySite(HistoryGroup):
    site: str | None


class HistoryPublic(BaseModel):
    """Scenes across recordings, each recording counted once with its latest analysis."""

    scenes: int
    recordings: int
    latest_only: bool = Field(True, description="always true: earlier analyses of a recording are not counted")
    reanalysed: int = Field(description="recordings analysed more than once (counted with their latest analysis)")
    excluded: int = Field(description="recordings these filters would show but that are excluded from history")
    methods: list[MethodCount] = Field(description="what the aggregates count")
    available: list[MethodCount] = Field(description="the methods and models to filter by (any method or model)")
    days: list[HistoryDay]
    sites: list[HistorySite]
