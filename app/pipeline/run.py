"""The engine's entry points: frames in, per-face/frame/scene/video emotions out."""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import replace

import numpy as np

from app.pipeline.analyzer import DetectedBatch, FrameAnalyzer, valence_changes
from app.pipeline.appearance import AppearanceLog, cut_indices
from app.pipeline.baseline import participant_baseline
from app.pipeline.config import PipelineConfig, SceneRule
from app.pipeline.fuse import frame_weight, fused_result, make_face, predominant
from app.pipeline.gaps import gap_fills
from app.pipeline.people import people_of
from app.pipeline.protocols import EmotionClassifier, FaceDetector
from app.pipeline.scenes import SceneSpan, count_people, segment_scenes
from app.pipeline.shares import combine, frame_shares, span_confidence
from app.pipeline.smooth import two_sided
from app.pipeline.sources import FrameSource
from app.pipeline.store import FrameStore
from app.pipeline.types import Analysis, FaceBox, Frame, FrameResult, Scene, SourceInfo, Valence

Progress = Callable[[int, int | None], None]  # (frames done, frames expected or None)


def smooth_recording(
    frames: FrameStore, config: PipelineConfig, fps: float, appearance: AppearanceLog | None = None
) -> FrameStore:
    """The two-sided pass over a recording analysed with ``FrameAnalyzer(two_sided=True)``: each
    track's readings smoothed both ways (app/pipeline/smooth.py), faces with no reading near them
    dropped, short holes in a track filled (app/pipeline/gaps.py), each frame fused again. With
    ``appearance`` (the analyzer's descriptors of each track) a track is also cut where its person
    changes, and each later person gets a track number of its own. One pass per track over packed
    columns: memory stays flat."""
    cols = frames.face_columns()
    times = np.where(np.isnan(cols.time), (cols.number - 1) / fps, cols.time)
    reliability = np.nan_to_num(cols.reliability, nan=1.0)
    weights = np.maximum(reliability, 0.0) ** config.reliability_power
    probs, smoothed_r = cols.probs.copy(), reliability.copy()
    keep = weights > 0
    changes, baseline = valence_changes(config), participant_baseline(config)
    order = np.argsort(cols.track, kind="stable")
    starts = np.flatnonzero(np.diff(cols.track[order], prepend=-2))
    tracks = cols.track.copy()  # a track's later people renumbered after the last track
    fresh = int(tracks.max(initial=-1)) + 1
    frame_times = frames.frame_times(fps)
    fills: dict[int, list[tuple[FaceBox, np.ndarray, int]]] = {}  # frame index -> faces put back
    for idx in np.split(order, starts[1:]):
        if not len(idx) or cols.track[idx[0]] < 0:
            continue
        people = [] if appearance is None else cut_indices(times[idx], appearance.cut_times(int(cols.track[idx[0]])))
        values, mass = two_sided(
            times[idx],
            np.column_stack([cols.probs[idx], reliability[idx]]),
            weights[idx],
            config.smooth_tau_s,
            changes,
            baseline,
            people,
        )
        probs[idx], smoothed_r[idx], keep[idx] = values[:, :-1], values[:, -1], mass > 0
        for n, part in enumerate(np.split(idx, people)):
            if n:
                tracks[part], fresh = fresh, fresh + 1
            kept = part[keep[part]]
            holes = gap_fills(
                cols.frame[kept],
                cols.box[kept],
                np.column_stack([probs[kept], smoothed_r[kept]]),
                frame_times,
                config.fill_gaps_s,
            )
            for f, box, v in zip(holes.frame.tolist(), holes.box, holes.values, strict=True):
                fills.setdefault(f, []).append((FaceBox(*(float(x) for x in box)), v, int(tracks[part[0]])))
    has_reliability = config.reliability
    out = FrameStore()
    k = 0
    for i, frame in enumerate(frames):
        faces = []
        for face in frame.faces:
            if keep[k]:
                track = face.track if face.track is None else int(tracks[k])
                faces.append(make_face(face.box, probs[k], track, smoothed_r[k] if has_reliability else None))
            k += 1
        for box, v, track in fills.get(i, ()):
            faces.append(make_face(box, v[:-1], track, float(v[-1]) if has_reliability else None))
        out.append(fused_result(frame, faces, frame.biggest_face_area, config))
    return out


def _batches(frames: Iterable[Frame], size: int) -> Iterator[list[Frame]]:
    pending: list[Frame] = []
    for frame in frames:
        pending.append(frame)
        if len(pending) >= size:
            yield pending
            pending = []
    if pending:
        yield pending


def iter_results(frames: Iterable[Frame], analyzer: FrameAnalyzer, *, batch: int) -> Iterator[FrameResult]:
    """Analyse a stream of frames in batches of ``batch`` frames, yielding results in order.

    Detection of the next batch runs in a thread while this one is classified and fused
    (OpenCV and torch both release the GIL), one batch ahead at most.
    """
    detected: queue.Queue[DetectedBatch | BaseException | None] = queue.Queue(maxsize=1)
    stop = threading.Event()

    def produce() -> None:
        try:
            for frames_batch in _batches(frames, batch):
                item = analyzer.detect(frames_batch)
                while not stop.is_set():
                    try:
                        detected.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            detected.put(None)
        except BaseException as exc:  # surfaced in the consumer
            detected.put(exc)

    def consume() -> Iterator[DetectedBatch]:
        while True:
            item = detected.get()
            if item is None:
                return
            if isinstance(item, BaseException):
                raise item
            yield item

    worker = threading.Thread(target=produce, name="detect", daemon=True)
    worker.start()
    try:
        yield from analyzer.classify_stream(consume())
    finally:
        stop.set()
        while worker.is_alive():
            try:
                detected.get_nowait()
            except queue.Empty:
                worker.join(0.05)


def scene_emotion(
    frames: Iterable[FrameResult],
    polar_weight: float,
    *,
    by_confidence: bool = False,
    rule: SceneRule = SceneRule.FRAMES,
) -> Valence | None:
    """Predominant frame emotion, frames without a face left out (the paper's rule for scenes).

    ``rule`` FRAMES (default): each frame counts once (``polar_weight`` and ``by_confidence`` are
    not used). WEIGHTED: a polar frame counts ``polar_weight`` times a neutral one and, with
    ``by_confidence``, each frame weighs its :func:`~app.pipeline.fuse.frame_weight` (far, uncertain frames count less).
    Ties go to the frames' summed valence mass, then positive, negative, neutral."""
    weighted = rule is SceneRule.WEIGHTED
    emotions, masses, weights = [], [], []
    for f in frames:
        if f.emotion is not None:
            emotions.append(f.emotion)
            masses.append(f.valence_probs)
            weight = frame_weight(f.faces, f.emotion) if weighted and by_confidence else None
            weights.append(1.0 if weight is None else weight)
    return predominant(emotions, polar_weight=polar_weight if weighted else 1.0, tiebreak=masses, weights=weights)


def key_frame(frames: Iterable[FrameResult]) -> int:
    """The frame holding the biggest face (earliest on ties); the first frame if none has a face."""
    first: int | None = None
    best_area, best = 0.0, 0
    for f in frames:
        first = f.number if first is None else first
        if f.biggest_face_area > best_area:
            best_area, best = f.biggest_face_area, f.number
    assert first is not None, "a scene has at least one frame"
    return best if best_area > 0 else first


def span_frames(frames: Sequence[FrameResult], start: int, end: int) -> Iterator[FrameResult]:
    """Frames ``start``..``end`` (1-based, inclusive), one at a time."""
    return (frames[i] for i in range(start - 1, end))


def build_scenes(
    frames: Sequence[FrameResult],
    spans: Sequence[SceneSpan],
    polar_weight: float,
    *,
    by_confidence: bool = False,
    rule: SceneRule = SceneRule.FRAMES,
    calibration: tuple[float, float] = (0.0, 0.0),
) -> list[Scene]:
    """Each span's emotion (by ``rule``, see :func:`scene_emotion`), key frame, people, shares and
    confidence (shares.span_confidence with ``calibration``)."""
    scenes = []
    for span in spans:
        members = span_frames(frames, span.start_frame, span.end_frame)
        emotion = scene_emotion(members, polar_weight, by_confidence=by_confidence, rule=rule)
        key = key_frame(span_frames(frames, span.start_frame, span.end_frame))
        people = count_people(span_frames(frames, span.start_frame, span.end_frame))
        shares = frame_shares(span_frames(frames, span.start_frame, span.end_frame), units=people)
        confidence = span_confidence(shares, emotion, calibration)
        scenes.append(Scene(span.number, span.start_frame, span.end_frame, emotion, key, people, shares, confidence))
    return scenes


def summarise(
    info: SourceInfo, config: PipelineConfig, frames: Sequence[FrameResult], timings: dict[str, float] | None = None
) -> Analysis:
    """Scenes (Algorithm 1), scene and video emotions for analysed frames."""
    spans = segment_scenes(
        [f.biggest_face_area for f in frames], config.beta, config.scene_min_drop, config.scene_block_stat
    )
    by_confidence, rule = config.weigh_frames_by_confidence, config.scene_rule
    calibration = config.span_calibration
    scenes = build_scenes(
        frames, spans, config.polar_weight, by_confidence=by_confidence, rule=rule, calibration=calibration
    )
    video = scene_emotion(frames, config.polar_weight, by_confidence=by_confidence, rule=rule)
    shares = combine(s.shares for s in scenes if s.shares is not None)
    scene_of = [0] * len(frames)
    for sc in scenes:
        scene_of[sc.start_frame - 1 : sc.end_frame] = [sc.number] * sc.frame_count
    people = tuple(people_of(frames, scene_of))
    confidence = span_confidence(shares, video, calibration)
    return Analysis(info, config.summary(), frames, tuple(scenes), video, timings or {}, shares, people, confidence)


def analyze(
    source: FrameSource,
    config: PipelineConfig,
    detector: FaceDetector,
    classifier: EmotionClassifier,
    *,
    progress: Progress | None = None,
) -> Analysis:
    """Run the whole engine over a source. Unrelated photos are read one by one (no tracks);
    a recording's tracks are smoothed both ways once it is read."""
    if source.info.kind in ("photos", "image"):
        config = config.for_photos()
    fps = source.info.fps or config.default_fps
    two_way = config.smoothing and config.smooth_two_sided
    analyzer = FrameAnalyzer(config, detector, classifier, fps=fps, two_sided=two_way)
    started = time.perf_counter()
    results = FrameStore()
    expected = source.info.frames or None
    for result in iter_results(source, analyzer, batch=config.batch_frames):
        results.append(result)
        if progress is not None:
            progress(len(results), expected)
    smooth_s = time.perf_counter()
    if two_way:
        results = smooth_recording(results, config, fps, analyzer.appearance)
    smooth_s = time.perf_counter() - smooth_s
    wall = time.perf_counter() - started
    info = replace(source.info, frames=len(results), decode_errors=source.decode_errors)
    t = analyzer.times
    timings = {
        "wall_s": wall,
        "decode_s": float(getattr(source, "decode_seconds", 0.0)),
        "detect_s": t.detect,
        "classify_s": t.classify,
        "fuse_s": t.fuse,
        "smooth_s": smooth_s,
    }
    return summarise(info, config, results, timings)
