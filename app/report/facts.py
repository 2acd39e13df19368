"""What a report says, from the engine's analysis document: the group's shares, scenes, people,
method and the caveats a reader must know (frames without a face, low confidence, a video not
read whole, few people behind a share)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.pipeline.shares import LOW_CONFIDENCE, combine, shares_document, shares_from_document
from app.pipeline.types import decode_warning

VALENCE_NAMES = ("positive", "neutral", "negative")
#: below this many people, a share says little about "the group" (its interval is wide)
FEW_PEOPLE = 5


@dataclass(frozen=True)
class Meta:
    """What the analysis document does not hold: what the recording is and where it came from."""

    title: str
    site: str | None = None
    robot: str | None = None
    recorded_at: str | None = None  # ISO date and time
    decode_errors: int = 0
    recording_id: int | None = None


@dataclass
class RecordingFacts:
    meta: Meta
    source: dict[str, Any]
    settings: dict[str, Any]
    video: dict[str, Any]
    scenes: list[dict[str, Any]]
    people: list[dict[str, Any]]
    frames: list[dict[str, Any]]
    caveats: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float | None:
        fps, n = self.source.get("fps"), self.source.get("frames") or 0
        return n / fps if fps else None


def _shares(video: dict[str, Any], scenes: list[dict[str, Any]]) -> dict[str, Any]:
    """The recording's shares; documents older than shares get them from their scenes' counts."""
    if video.get("shares"):
        return dict(video["shares"])
    parts = [shares_from_document(s["shares"]) for s in scenes if s.get("shares")]
    return shares_document(combine(parts)) if parts else {}


def recording_facts(doc: dict[str, Any], meta: Meta) -> RecordingFacts:
    video = dict(doc.get("video") or {})
    scenes = list(doc.get("scenes") or [])
    video["shares"] = _shares(video, scenes)
    facts = RecordingFacts(
        meta=meta,
        source=dict(doc.get("source") or {}),
        settings=dict(doc.get("settings") or {}),
        video=video,
        scenes=scenes,
        people=list(doc.get("people") or []),
        frames=list(doc.get("frames") or []),
    )
    facts.caveats = recording_caveats(facts)
    return facts


def recording_caveats(f: RecordingFacts) -> list[str]:
    out = []
    warning = decode_warning(int(f.source.get("frames") or 0), f.source.get("expected_frames"), f.meta.decode_errors)
    if warning:
        out.append(f"The video was not read whole: {warning}. Everything here covers the decoded frames only.")
    frames = len(f.frames) or int(f.video["shares"].get("frames") or 0)
    no_face = (
        sum(1 for fr in f.frames if fr.get("emotion") is None)
        if f.frames
        else (frames - int(f.video["shares"].get("with_face") or 0))
    )
    if frames and no_face:
        out.append(
            f"{no_face} of {frames} frames ({100 * no_face / frames:.0f}%) show no face: they count in no share "
            "(a face must be about 20 px tall to be found)."
        )
    if frames and frames == no_face:
        out.append("No face was found at all: there is no emotion to report.")
    unsure = [fr for fr in f.frames if fr.get("confidence") is not None and fr["confidence"] < LOW_CONFIDENCE]
    if unsure:
        out.append(
            f"{len(unsure)} {'frame was' if len(unsure) == 1 else 'frames were'} read with low confidence (below "
            f"{LOW_CONFIDENCE:.0%} likely right): faces that disagree, or small, turned or blurred ones."
        )
    if f.video.get("low_confidence"):
        out.append(
            f"The recording's group emotion itself was read with low confidence ({_pct(f.video.get('confidence'))})."
        )
    low = [str(s["number"]) for s in f.scenes if s.get("low_confidence")]
    if low:
        out.append(f"Scene{'s' if len(low) > 1 else ''} {', '.join(low)}: read with low confidence.")
    if f.video["shares"].get("mixed"):
        out.append("The group was mixed: no valence holds a clear majority, so the predominant one says little.")
    people = len(f.people)
    if 0 < people < FEW_PEOPLE:
        out.append(
            f"Only {people} {'person' if people == 1 else 'people'} seen: the intervals count people, not frames, "
            "and are wide; a share of a few people is no survey."
        )
    return out


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.0f}%"


# ---- a site over a date range --------------------------------------------------------------------


@dataclass
class SiteFacts:
    site: str
    start: str | None
    end: str | None
    recordings: list[RecordingFacts]
    shares: dict[str, Any]
    scene_counts: dict[str, int]
    days: dict[str, dict[str, int]]  # date -> scenes per valence (and "none")
    caveats: list[str] = field(default_factory=list)


def site_facts(site: str, start: str | None, end: str | None, recordings: list[RecordingFacts]) -> SiteFacts:
    parts = [shares_from_document(r.video["shares"]) for r in recordings if r.video.get("shares")]
    shares = shares_document(combine(parts)) if parts else {}
    counts = dict.fromkeys((*VALENCE_NAMES, "none"), 0)
    days: dict[str, dict[str, int]] = {}
    for r in recordings:
        day = (r.meta.recorded_at or "")[:10] or "undated"
        per = days.setdefault(day, dict.fromkeys((*VALENCE_NAMES, "none"), 0))
        for s in r.scenes:
            key = s.get("emotion") or "none"
            counts[key] += 1
            per[key] += 1
    facts = SiteFacts(site, start, end, recordings, shares, counts, dict(sorted(days.items())))
    caveats = []
    if not recordings:
        caveats.append("No analysed recording of this site in this period.")
    for r in recordings:
        if any(c.startswith("The video was not read whole") for c in r.caveats):
            caveats.append(f"{r.meta.title}: the video was not read whole.")
    people = sum(len(r.people) for r in recordings)
    if recordings and people < FEW_PEOPLE:
        caveats.append(f"Only {people} people seen in all: the shares say little about visitors in general.")
    if shares.get("mixed"):
        caveats.append("Mixed overall: no valence holds a clear majority.")
    facts.caveats = caveats
    return facts
