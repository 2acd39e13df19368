"""Pydantic v2 schemas of the REST API: a family per entity."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Emotion = Literal["positive", "neutral", "negative"]


class Message(BaseModel):
    detail: str


class AnalysisSettings(BaseModel):
    """Engine settings of a job; unset values take the method's defaults."""

    model_config = ConfigDict(extra="forbid")

    beta: int | None = Field(None, ge=1, le=1000, description="frames per block for scene detection")
    detector: Literal["yunet", "haar"] | None = None
    fusion: Literal["predominant", "area", "mean"] | None = None
    method: Literal["default", "paper"] = "default"
    model: str | None = Field(None, max_length=200, description="minixception, minixception-ft or a registered name")


class JobPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    status: str
    attempt: int
    progress: float
    error: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None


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
    emotion: Emotion | None
    error: str | None
    progress: float
    scenes: int
    created_at: datetime
    finished_at: datetime | None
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
    created_at: datetime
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
    recorded_at: datetime


class SceneHistoryPublic(BaseModel):
    data: list[SceneHistoryItem]
    count: int


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    database: bool
    queue: bool
    worker: bool
    detail: dict[str, str]
