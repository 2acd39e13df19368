"""The engine's entry points: frames in, per-face/frame/scene/video emotions out."""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.fuse import fuse_faces, predominant
from app.pipeline.protocols import EmotionClassifier, FaceDetector
from app.pipeline.quality import sharpness
from app.pipeline.scenes import SceneSpan, segment_scenes
from app.pipeline.sources import FrameSource
from app.pipeline.store import FrameStore
from app.pipeline.track import IoUTracker
from app.pipeline.types import EMOTIONS, Analysis, Face, FaceBox, Frame, FrameResult, Image, Scene, SourceInfo, Valence

Progress = Callable[[int, int | None], None]  # (frames done, frames expected or None)


@dataclass(slots=True)
class StageTimes:
    detect: float = 0.0
    classify: float = 0.0
    fuse: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class FrameStamp:
    """What fusion needs of a frame once its faces are cropped (the image is let go)."""

    number: int
    time_s: float | None
    file: str | None


@dataclass(slots=True)
class DetectedBatch:
    frames: tuple[FrameStamp, ...]
    per_frame: list[tuple[list[FaceBox], list[bool]]]  # boxes and whether each is judged
    crops: list[Image]  # the judged faces' crops, in order


class FrameAnalyzer:
    """Per-frame analysis with the state a stream needs (tracks, smoothing). One per recording."""

    def __init__(self, config: PipelineConfig, detector: FaceDetector, classifier: EmotionClassifier) -> None:
        self.config = config
        self.detector = detector
        self.classifier = classifier
        self.tracker = IoUTracker(min_iou=config.track_iou, max_age=config.track_max_age) if config.tracking else None
        self.times = StageTimes()

    def process(self, frames: Sequence[Frame]) -> list[FrameResult]:
        """Analyse frames in order; all their judgeable faces go through the classifier in one batch."""
        return self.classify_and_fuse(self.detect(frames))

    def detect(self, frames: Sequence[Frame]) -> DetectedBatch:
        """Stage 1 (thread-safe with respect to stage 2 of an earlier batch): faces and crops."""
        t0 = time.perf_counter()
        per_frame: list[tuple[list[FaceBox], list[bool]]] = []
        crops = []
        for frame in frames:
            boxes, judged = [], []
            for box in self.detector.detect(frame.image):
                crop = crop_face(frame.image, box, self.config.crop_margin)
                if crop.size == 0:
                    continue
                ok = self._judgeable(box, crop)
                boxes.append(box)
                judged.append(ok)
                if ok:
                    crops.append(crop)
            per_frame.append((boxes, judged))
        self.times.detect += time.perf_counter() - t0
        stamps = tuple(FrameStamp(f.number, f.time_s, f.file) for f in frames)
        return DetectedBatch(stamps, per_frame, crops)

    def classify_and_fuse(self, batch: DetectedBatch) -> list[FrameResult]:
        """Stage 2 for one batch (live streams): classify its crops at once, then track, smooth, fuse."""
        probs = self._classify(batch.crops)
        t = time.perf_counter()
        results = []
        row = 0
        for stamp, (boxes, judged) in zip(batch.frames, batch.per_frame, strict=True):
            n = sum(judged)
            results.append(self._fuse_frame(stamp, boxes, judged, probs[row : row + n]))
            row += n
        self.times.fuse += time.perf_counter() - t
        return results

    def classify_stream(self, batches: Iterable[DetectedBatch]) -> Iterator[FrameResult]:
        """Stage 2 for a recording: crops go to the classifier in batches of exactly
        ``classifier.batch_size``, carried across frames (one shape, so memory stays flat and no
        work is spent on padding); each frame is fused, in order, once all its crops are read."""
        size = max(1, self.classifier.batch_size)
        waiting: deque[tuple[FrameStamp, list[FaceBox], list[bool]]] = deque()
        crops: list[Image] = []  # not yet classified, in order
        read: deque[np.ndarray] = deque()  # probability rows of classified crops not yet fused

        def ready() -> Iterator[FrameResult]:
            while waiting and (n := sum(waiting[0][2])) <= len(read):
                stamp, boxes, judged = waiting.popleft()
                t = time.perf_counter()
                probs = np.stack([read.popleft() for _ in range(n)]) if n else np.empty((0, len(EMOTIONS)))
                result = self._fuse_frame(stamp, boxes, judged, probs)
                self.times.fuse += time.perf_counter() - t
                yield result

        for batch in batches:
            waiting.extend((stamp, *faces) for stamp, faces in zip(batch.frames, batch.per_frame, strict=True))
            crops.extend(batch.crops)
            while len(crops) >= size:
                read.extend(self._classify(crops[:size]))
                del crops[:size]
            yield from ready()
        if crops:
            read.extend(self._classify(crops))
        yield from ready()
        assert not waiting and not read, "every frame is fused, every reading used"

    def _classify(self, crops: Sequence[Image]) -> np.ndarray:
        t = time.perf_counter()
        probs = self.classifier.predict(crops).astype(np.float64)
        self.times.classify += time.perf_counter() - t
        return probs

    def _judgeable(self, box: FaceBox, crop: Image) -> bool:
        """Big and sharp enough for its expression to be read (always, with the paper's method)."""
        cfg = self.config
        if min(box.w, box.h) < cfg.min_judge_px:
            return False
        return not (cfg.min_sharpness > 0 and sharpness(crop) < cfg.min_sharpness)

    def _fuse_frame(
        self, frame: FrameStamp, boxes: list[FaceBox], judged: list[bool], probs: np.ndarray
    ) -> FrameResult:
        """Track, smooth and fuse. A face too small or blurred to judge keeps its track's last
        reading; one with no history is left out of the frame's faces (but not of its face size)."""
        cfg = self.config
        ids: list[int | None] = (
            list(self.tracker.update(frame.number, boxes)) if self.tracker is not None else [None] * len(boxes)
        )
        faces = []
        readings = iter(probs)
        for box, ok, track in zip(boxes, judged, ids, strict=True):
            p: np.ndarray | None = next(readings) if ok else None
            if self.tracker is not None and track is not None:
                if p is not None and cfg.smoothing_alpha < 1.0:
                    p = self.tracker.smooth(track, p, cfg.smoothing_alpha)
                elif p is not None:
                    self.tracker.remember(track, p)
                else:
                    p = self.tracker.last(track)
            if p is None:
                continue
            faces.append(Face(box, tuple(round(float(v), 5) for v in p), track))
        emotion, mass = fuse_faces(faces, fusion=cfg.fusion, polar_weight=cfg.polar_weight)
        # faces too small to judge still tell how near the group is: Algorithm 1 sees every detection
        area = max((b.area for b in boxes), default=0.0)
        return FrameResult(frame.number, frame.time_s, frame.file, tuple(faces), emotion, mass, area)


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


def scene_emotion(frames: Iterable[FrameResult], polar_weight: float) -> Valence | None:
    """Predominant frame emotion, frames without a face left out (the paper's rule for scenes)."""
    emotions, masses = [], []
    for f in frames:
        if f.emotion is not None:
            emotions.append(f.emotion)
            masses.append(f.valence_probs)
    return predominant(emotions, polar_weight=polar_weight, tiebreak=masses)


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


def build_scenes(frames: Sequence[FrameResult], spans: Sequence[SceneSpan], polar_weight: float) -> list[Scene]:
    scenes = []
    for span in spans:
        emotion = scene_emotion(span_frames(frames, span.start_frame, span.end_frame), polar_weight)
        key = key_frame(span_frames(frames, span.start_frame, span.end_frame))
        scenes.append(Scene(span.number, span.start_frame, span.end_frame, emotion, key))
    return scenes


def summarise(
    info: SourceInfo, config: PipelineConfig, frames: Sequence[FrameResult], timings: dict[str, float] | None = None
) -> Analysis:
    """Scenes (Algorithm 1), scene and video emotions for analysed frames."""
    spans = segment_scenes([f.biggest_face_area for f in frames], config.beta, config.scene_min_drop)
    scenes = build_scenes(frames, spans, config.polar_weight)
    video = scene_emotion(frames, config.polar_weight)
    return Analysis(info, config.summary(), frames, tuple(scenes), video, timings or {})


def analyze(
    source: FrameSource,
    config: PipelineConfig,
    detector: FaceDetector,
    classifier: EmotionClassifier,
    *,
    progress: Progress | None = None,
) -> Analysis:
    """Run the whole engine over a source."""
    analyzer = FrameAnalyzer(config, detector, classifier)
    started = time.perf_counter()
    results = FrameStore()
    expected = source.info.frames or None
    for result in iter_results(source, analyzer, batch=config.batch_frames):
        results.append(result)
        if progress is not None:
            progress(len(results), expected)
    wall = time.perf_counter() - started
    info = replace(source.info, frames=len(results), decode_errors=source.decode_errors)
    t = analyzer.times
    timings = {
        "wall_s": wall,
        "decode_s": float(getattr(source, "decode_seconds", 0.0)),
        "detect_s": t.detect,
        "classify_s": t.classify,
        "fuse_s": t.fuse,
    }
    return summarise(info, config, results, timings)
