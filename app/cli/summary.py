"""What `groupmood analyze` prints when it is done: the source, the method, then the scenes of a
recording or, for photos, each photo with its faces."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from pathlib import Path

from app.pipeline import shares as sh
from app.pipeline.types import VALENCES, Analysis, FrameResult, Valence

#: photos listed one per line at most; the rest are counted (the CSV and JSON list every one)
MAX_PHOTO_ROWS = 25

KIND_NOTES = {
    "photos": "images read as unrelated photos, each on its own (no tracks, no smoothing); "
    "--images frames if they are a video's frames",
    "frames": "images read as the frames of one video (faces tracked and smoothed across them); "
    "--images photos if they are unrelated",
}


def _fmt_time(seconds: float | None) -> str:
    return "" if seconds is None else f"{seconds:6.1f}s"


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _smoothing(settings: Mapping[str, object]) -> str:
    tau = settings.get("smooth_tau_s") or 0
    return f"smoothing {tau:g} s" if tau else "no smoothing"


def print_summary(analysis: Analysis) -> None:
    s, t = analysis.source, analysis.timings
    wall = t.get("wall_s", 0.0)
    fps = s.frames / wall if wall else 0.0
    faces = sum(len(f.faces) for f in analysis.frames)
    with_face = sum(1 for f in analysis.frames if f.faces)
    st = analysis.settings
    photos = s.kind in ("photos", "image")
    noun = "photo" if photos else "frame"
    print(
        f"{Path(s.path).name}: {_count(s.frames, noun)}, {s.width}x{s.height}"
        + (f", {s.fps:.2f} fps" if s.fps else "")
        + f" - analysed in {wall:.1f} s ({fps:.0f} {noun}s/s)"
    )
    if s.kind in KIND_NOTES:
        print(KIND_NOTES[s.kind])
    if photos:  # the default reads a photo's faces mirrored too (PipelineConfig.photo_flip_tta)
        how = "each face read once" if st["method"] == "paper" else "each face read as it is and mirrored"
    else:
        how = f"beta={st['beta']}, {_smoothing(st)}"
    print(
        f"method {st['method']}: {st['detector']} faces, {st['model']} emotions, {st['fusion']} fusion, "
        f"{how}; {_count(faces, 'face')} with an emotion, in {with_face} of {_count(s.frames, noun)}"
    )
    if s.decode_warning:
        print(f"warning: {s.decode_warning}")
    if photos:
        _print_photos(analysis)
        return
    rule = "each frame with a face once" if st.get("scene_rule", "frames") == "frames" else "frames weighted"
    print(f"{'scene':>5}  {'frames':>11}  {'start':>7}  {'end':>7}  {'people':>6}  {'emotion':<8}  shares ({rule})")
    for sc in analysis.scenes:
        first, last = analysis.frames[sc.start_frame - 1], analysis.frames[sc.end_frame - 1]
        shares = sh.text(sc.shares) if sc.shares is not None else ""
        print(
            f"{sc.number:>5}  {sc.start_frame:>5}-{sc.end_frame:<5}  {_fmt_time(first.time_s):>7}  "
            f"{_fmt_time(last.time_s):>7}  {sc.people:>6}  {sc.emotion or 'no face':<8}  {shares}"
        )
    video = f"video emotion: {analysis.emotion or 'no face'}"
    if analysis.shares is not None and analysis.shares.with_face:
        video += f" - {sh.text(analysis.shares)}{_interval(analysis.shares, analysis.emotion)}"
    print(video)
    if analysis.people:
        people = ", ".join(
            f"#{p.track} {p.emotion} {p.shares.share(p.emotion):.0%}{' mixed' if p.shares.mixed else ''}"
            for p in analysis.people
            if p.emotion is not None
        )
        n = len(analysis.people)
        print(f"{n} {'person' if n == 1 else 'people'} (tracks): {people}")


def _interval(s: sh.Shares, emotion: Valence | None) -> str:
    """`` (95% over 3 people: positive 20-80%)`` for the share of ``emotion``, the answer shown
    (on a tie of shares the top share may be another valence), else the top share; empty without people."""
    top = emotion or s.predominant
    bounds = s.interval(top) if top is not None else None
    if bounds is None:
        return ""
    people = "person" if s.units == 1 else "people"
    return f" ({sh.LEVEL:.0%} over {s.units} {people}: {top} {bounds[0]:.0%}-{bounds[1]:.0%})"


def _faces_text(frame: FrameResult) -> str:
    """Each face's emotion and probability, biggest face first."""
    faces = sorted(frame.faces, key=lambda f: f.box.w * f.box.h, reverse=True)
    return ", ".join(f"{face.label} {max(face.probs):.0%}" for face in faces)


def _print_photos(analysis: Analysis) -> None:
    """Photos are unrelated: each photo's faces and emotion, then how many were of each valence."""
    frames = analysis.frames
    width = min(40, max(len("photo"), *(len(Path(f.file or "").name) for f in frames)))
    print(f"{'photo':<{width}}  {'faces':>5}  {'emotion':<8}  faces (biggest first)")
    for f in frames[:MAX_PHOTO_ROWS]:
        name = Path(f.file or f"frame {f.number}").name
        name = name if len(name) <= width else name[: width - 1] + "…"
        print(f"{name:<{width}}  {len(f.faces):>5}  {f.emotion or 'no face':<8}  {_faces_text(f)}")
    if len(frames) > MAX_PHOTO_ROWS:
        print(f"... and {len(frames) - MAX_PHOTO_ROWS} more photos (--csv or --json lists every one)")
    if len(frames) > 1:
        counts = Counter(f.emotion for f in frames)
        parts = [f"{counts[v]} {v}" for v in VALENCES] + [f"{counts[None]} without a face"]
        print(f"{_count(len(frames), 'photo')}: {', '.join(parts)}")
    print(f"{'emotion over all the photos' if len(frames) > 1 else 'group emotion'}: {analysis.emotion or 'no face'}")
