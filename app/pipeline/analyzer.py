"""Frame by frame: faces found (and looked for again), tracked, read, smoothed forward and fused.

``FrameAnalyzer`` is the one per-frame engine the recording path (app/pipeline/run.py), the worker
and the live websocket all drive."""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from app.pipeline import schedule
from app.pipeline.appearance import AppearanceLog, Describer
from app.pipeline.baseline import participant_baseline
from app.pipeline.coast import TracksSnapshot
from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.fuse import fused_result, make_face
from app.pipeline.identity import default_describer
from app.pipeline.protocols import EmotionClassifier, FaceDetector
from app.pipeline.quality import sharpness
from app.pipeline.reliability import load_reliability, reading_features
from app.pipeline.schedule import FarSearch, Stability
from app.pipeline.smooth import ChangeModel, ForwardSmoother, reading_weight
from app.pipeline.store import FrameStore
from app.pipeline.track import KalmanTracker
from app.pipeline.types import EMOTIONS, VALENCE_SUM, FaceBox, Frame, FrameResult, Image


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
class DetectedFrame:
    boxes: list[FaceBox]
    judged: list[bool]  # whether each box goes to the classifier
    sharpness: list[float]  # of each judged box's crop (quality.sharpness); 0 for the others
    tracks: list[int | None] = field(default_factory=list)  # each box's track (empty: no tracking)


@dataclass(slots=True)
class DetectedBatch:
    frames: tuple[FrameStamp, ...]
    per_frame: list[DetectedFrame]
    crops: list[Image]  # the judged faces' crops, in order


class FrameAnalyzer:
    """Per-frame analysis with the state a stream needs (tracks, smoothing). One per recording.

    Live streams and the worker get each frame's final answer at once: readings are smoothed
    forward (causally) per track. With ``two_sided`` (a whole recording, see :func:`analyze`) the
    frames carry each face's raw reading and reliability instead (0 for a face not read), for
    :func:`smooth_recording` to smooth both ways once the recording is read.
    """

    def __init__(
        self,
        config: PipelineConfig,
        detector: FaceDetector,
        classifier: EmotionClassifier,
        *,
        fps: float | None = None,
        two_sided: bool = False,
        record_raw: bool = False,
        describer: Describer | None = None,
    ) -> None:
        self.config = config
        self.detector = detector
        self.classifier = classifier
        self.fps = fps or config.default_fps
        self.tracker = KalmanTracker(config.tracker_settings(), fps=self.fps) if config.tracking else None
        self.reliability = load_reliability(config.model) if config.reliability else None
        self.raw = two_sided and config.smoothing
        #: ``record_raw`` (a live stream that is stored): besides each frame's forward answer, the
        #: frame as ``two_sided`` would have given it, kept here for one two-sided pass at the end
        self.raw_frames: FrameStore | None = FrameStore() if record_raw and config.smoothing and not self.raw else None
        #: each track's face descriptors, for a recording's two-sided pass to cut tracks where the
        #: person changes (``describer``: by default face-api's recognition network,
        #: app/pipeline/identity.py). Not on live streams: it would lengthen their frames' answers.
        policy = config.appearance_policy() if self.raw else None
        self.appearance = None if policy is None else AppearanceLog(policy, describer or default_describer())
        self.smoother = (
            ForwardSmoother(
                config.smooth_tau_s, config.reliability_power, valence_changes(config), participant_baseline(config)
            )
            if config.smoothing and not self.raw
            else None
        )
        self.times = StageTimes()
        self.reads = config.read_policy()
        self.far = config.far_policy(self.fps)
        # stage 1 (detect) writes _read_at, stage 2 (fuse) _runs: each dict has one writer
        self._read_at: dict[int, float] = {}  # track -> when a face of it was last read
        self._runs: dict[int, tuple[int, int]] = {}  # track -> (valence of its latest readings, how many in a row)
        self._detected_at: float | None = None  # when faces were last detected
        self._far_frame_at: float | None = None  # when the whole frame was last searched for far faces
        self._far_found: list[FaceBox] = []  # the small faces that search found

    def process(self, frames: Sequence[Frame]) -> list[FrameResult]:
        """Analyse frames in order; all their judgeable faces go through the classifier in one batch."""
        return self.classify_and_fuse(self.detect(frames))

    def detect(self, frames: Sequence[Frame]) -> DetectedBatch:
        """Stage 1 (thread-safe with respect to stage 2 of an earlier batch): faces, their tracks,
        and the crops to read: a face is read if it is judgeable and its track was not read in the
        last ``1 / max_reads_per_s`` seconds (between reads it takes its track's smoothed reading).
        Faces are detected at most ``max_detects_per_s`` times a second; between, the tracks coast."""
        t0 = time.perf_counter()
        per_frame: list[DetectedFrame] = []
        crops = []
        for frame in frames:
            now = self._now(frame.number, frame.time_s)
            if self.tracker is not None and not self._detect_due(now):
                coasted = self.tracker.coast(now)
                boxes = [box for _, box in coasted]
                n = len(boxes)
                per_frame.append(DetectedFrame(boxes, [False] * n, [0.0] * n, [t for t, _ in coasted]))
                continue
            self._detected_at = now
            kept = []
            for box in self._find_faces(frame.image, now):
                crop = crop_face(frame.image, box, self.config.frame_crop_margin)
                if crop.size:
                    kept.append((box, crop))
            boxes = [box for box, _ in kept]
            tracks = self.tracker.update(frame.number, boxes, now) if self.tracker is not None else []
            limit = self.config.untracked_weak_max_px
            if tracks and limit > 0:  # weak, no track, and big: more often background than a face
                keep = [i for i, (b, t) in enumerate(zip(boxes, tracks, strict=True)) if t is not None or b.h < limit]
                kept, boxes, tracks = [kept[i] for i in keep], [boxes[i] for i in keep], [tracks[i] for i in keep]
            found = DetectedFrame(boxes, [], [], list(tracks))
            for i, (box, crop) in enumerate(kept):
                track = tracks[i] if tracks else None
                due = self._due(track, now)
                sharp = sharpness(crop) if due else 0.0
                ok = due and self._judgeable(box, sharp)
                if ok:
                    if track is not None:
                        self._read_at[track] = now
                    crops.append(crop)
                found.judged.append(ok)
                found.sharpness.append(sharp)
                if self.appearance is not None:
                    self.appearance.offer(track, now, box.h, crop)
            per_frame.append(found)
        if self.appearance is not None:
            self.appearance.flush()
        self.times.detect += time.perf_counter() - t0
        stamps = tuple(FrameStamp(f.number, f.time_s, f.file) for f in frames)
        return DetectedBatch(stamps, per_frame, crops)

    def snapshot(self, number: int, time_s: float | None) -> TracksSnapshot:
        """What a frame after ``number`` (the frame just analysed) can be answered from without being
        read: each track seen at the last detection, as it was then, with its smoothed reading
        (app/pipeline/coast.py). A copy: the analyzer may go on while it is used."""
        seen = self.tracker.seen() if self.tracker is not None else []
        readings = [self.smoother.value(t.id) if self.smoother is not None else None for t in seen]
        return TracksSnapshot(number, self._now(number, time_s), tuple(zip(seen, readings, strict=True)))

    def _now(self, number: int, time_s: float | None) -> float:
        return time_s if time_s is not None else (number - 1) / self.fps

    def _find_faces(self, image: Image, now: float) -> list[FaceBox]:
        """The detector's faces, with the far-face search the schedule asks for
        (app/pipeline/schedule.py): while a tracked face smaller than ``far_search_below_px`` is
        about, the whole frame scaled up (the scale a group's faces were found at stays the same
        until they are all near, rather than switching back and forth as the nearest one crosses)
        or, between whole-frame searches (``far_frame_per_s``, ``far_frame_every``), the frame at its own scale plus
        the regions around the small tracked faces; with no small face tracked, the frame at its
        own scale and, if no face found there is near, the whole frame scaled up. Then each face
        tracked a moment ago that none of them covers is looked for again around where its track
        expects it (:meth:`_look_again`)."""
        cfg = self.config
        far = getattr(self.detector, "detect_far", None)
        boxes: list[FaceBox] | None = None
        if far is not None and cfg.far_search_scale > 1.0 and self.tracker is not None:
            smallest = self.tracker.smallest_recent()
            plan = schedule.far_search(now, self._far_frame_at, smallest, self.far)
            if plan is FarSearch.REGIONS:
                boxes = self._plain(image)
                boxes += self._far_regions(image, now, boxes)
            elif plan is not FarSearch.NONE:
                boxes = self._far_frame(far(image), now)
            elif self.far.frame_per_s > 0 and hasattr(self.detector, "detect_plain"):
                boxes = self._plain(image)
                biggest = max((b.h for b in boxes), default=None)
                if schedule.far_search_after(now, self._far_frame_at, biggest, self.far):
                    boxes += [b for b in self._far_frame(far(image), now) if not any(b.same_face(o) for o in boxes)]
                elif biggest is None or biggest < self.far.below_px:
                    boxes += self._far_regions(image, now, boxes)
        if boxes is None:
            boxes = list(self.detector.detect(image))
        return self._look_again(image, now, boxes)

    def _far_frame(self, found: list[FaceBox], now: float) -> list[FaceBox]:
        """A whole-frame far search's faces; its small ones are kept for the region searches until
        the next (a weak far face starts no track, yet it is where a far group is)."""
        self._far_frame_at = now
        self._far_found = [b for b in found if b.h < self.far.below_px]
        return found

    def _far_regions(self, image: Image, now: float, boxes: list[FaceBox]) -> list[FaceBox]:
        """The far search around where small faces are expected: the tracks' small faces, and the
        small faces the last whole-frame search found (within the tracker's recent window)."""
        regions = getattr(self.detector, "detect_regions", None)
        if regions is None or self.tracker is None:
            return []
        height, width = image.shape[:2]
        tracked = [b for _, b in self.tracker.expected(now)]
        expected = schedule.far_targets(tracked, self._far_found, now, self._far_frame_at, self.far)
        areas = schedule.far_regions(expected, width, height, self.far.region_pad, below_px=self.far.below_px)
        return [b for b in regions(image, areas) if not any(b.same_face(o) for o in boxes)]

    def _plain(self, image: Image) -> list[FaceBox]:
        plain = getattr(self.detector, "detect_plain", self.detector.detect)
        return list(plain(image))

    def _look_again(self, image: Image, now: float, boxes: list[FaceBox]) -> list[FaceBox]:
        """``boxes`` plus, for each recently tracked face they miss, the face the detector's
        ``detect_near`` finds closest to where the track expects it (within a face height of it
        and of a size the tracker would match), if any."""
        near = getattr(self.detector, "detect_near", None)
        if near is None or self.tracker is None or self.config.track_look_px <= 0:
            return boxes
        limit = self.config.track_max_scale_change
        for _, expected in self.tracker.expected(now):
            if any(b.same_face(expected) for b in boxes):
                continue
            best: tuple[float, FaceBox] | None = None
            for b in near(image, expected):
                ratio = max(b.h, expected.h) / max(min(b.h, expected.h), 1e-6)
                dist = math.dist(b.centre, expected.centre) / max(expected.h, 1.0)
                fits = ratio <= limit and dist <= 1.0 and not any(o.same_face(b) for o in boxes)
                if fits and (best is None or dist < best[0]):
                    best = (dist, b)
            if best is not None:
                boxes.append(best[1])
        return boxes

    def _detect_due(self, now: float) -> bool:
        """Whether faces are to be detected on the frame at ``now`` (else the tracks coast):
        :func:`schedule.detect_due`. Without smoothing a coasted face would have no reading to
        show: then every frame is detected."""
        rate = self.config.max_detects_per_s if self.config.smoothing else 0.0
        steady = self.tracker is None or self.tracker.steady()
        return schedule.detect_due(now, self._detected_at, rate, steady=steady)

    def _due(self, track: int | None, now: float) -> bool:
        """Whether a face of ``track`` is to be read now (:func:`schedule.read_due`; untracked
        faces always are; without smoothing every face is)."""
        if track is None:
            return True
        if len(self._read_at) > 512:  # forget tracks that ended long ago
            self._read_at = {k: v for k, v in self._read_at.items() if now - v < 60.0}
        last = self._read_at.get(track)
        valence, run = self._runs.get(track, (-1, 0))
        return schedule.read_due(now, Stability(valence, run, last), self.reads)

    def _note_reading(self, track: int | None, probs: np.ndarray, reliability: float | None) -> None:
        """Stage 2: a track's reading, for the read policy's stability (stage 1 reads it)."""
        if track is None or self.reads.stable_per_s <= 0:
            return
        valence, run = self._runs.get(track, (-1, 0))
        mass = probs @ VALENCE_SUM
        state = schedule.after_reading(
            Stability(valence, run), int(mass.argmax()), 1.0 if reliability is None else reliability, self.reads
        )
        if len(self._runs) > 512:
            self._runs = {k: v for k, v in self._runs.items() if k in self._read_at}
        self._runs[track] = (state.valence, state.run)

    def classify_and_fuse(self, batch: DetectedBatch) -> list[FrameResult]:
        """Stage 2 for one batch (live streams): classify its crops at once, then track, smooth, fuse."""
        probs = self._classify(batch.crops)
        t = time.perf_counter()
        results = []
        row = 0
        for stamp, found in zip(batch.frames, batch.per_frame, strict=True):
            n = sum(found.judged)
            results.append(self._fuse_frame(stamp, found, probs[row : row + n]))
            row += n
        self.times.fuse += time.perf_counter() - t
        return results

    def classify_stream(self, batches: Iterable[DetectedBatch]) -> Iterator[FrameResult]:
        """Stage 2 for a recording: crops go to the classifier in batches of exactly
        ``classifier.batch_size``, carried across frames (one shape, so memory stays flat and no
        work is spent on padding); each frame is fused, in order, once all its crops are read."""
        size = max(1, self.classifier.batch_size)
        waiting: deque[tuple[FrameStamp, DetectedFrame]] = deque()
        crops: list[Image] = []  # not yet classified, in order
        read: deque[np.ndarray] = deque()  # probability rows of classified crops not yet fused

        def ready() -> Iterator[FrameResult]:
            while waiting and (n := sum(waiting[0][1].judged)) <= len(read):
                stamp, found = waiting.popleft()
                t = time.perf_counter()
                probs = np.stack([read.popleft() for _ in range(n)]) if n else np.empty((0, len(EMOTIONS)))
                result = self._fuse_frame(stamp, found, probs)
                self.times.fuse += time.perf_counter() - t
                yield result

        for batch in batches:
            waiting.extend(zip(batch.frames, batch.per_frame, strict=True))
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
        if self.config.flip_tta:  # the mirrored crops as a batch of their own: the same batch shapes
            mirrored = [np.ascontiguousarray(c[:, ::-1]) for c in crops]
            probs = (probs + self.classifier.predict(mirrored).astype(np.float64)) / 2
        self.times.classify += time.perf_counter() - t
        return probs

    def _judgeable(self, box: FaceBox, sharp: float) -> bool:
        """Big and sharp enough for its expression to be read (always, with the paper's method)."""
        cfg = self.config
        if min(box.w, box.h) < cfg.min_judge_px:
            return False
        return not (cfg.min_sharpness > 0 and sharp < cfg.min_sharpness)

    def _reliabilities(self, found: DetectedFrame, probs: np.ndarray) -> list[float | None]:
        """Reliability of each judged face's reading (None: the method computes none)."""
        if self.reliability is None or not len(probs):
            return [None] * len(probs)
        judged = [i for i, ok in enumerate(found.judged) if ok]
        features = reading_features(
            np.asarray([found.boxes[i].h for i in judged]),
            np.asarray([found.sharpness[i] for i in judged]),
            np.asarray([found.boxes[i].score for i in judged]),
            probs,
        )
        return [float(r) for r in self.reliability.predict(features)]

    def _fuse_frame(self, frame: FrameStamp, found: DetectedFrame, probs: np.ndarray) -> FrameResult:
        """Smooth and fuse. A face not read (too small or blurred to judge, or its track read a moment
        ago) takes its track's smoothed reading; one with no reading near it is left out of the
        frame's faces (not of its face size)."""
        cfg = self.config
        boxes = found.boxes
        now = self._now(frame.number, frame.time_s)
        ids: list[int | None] = found.tracks or [None] * len(boxes)
        readings = iter(probs)
        reliabilities = iter(self._reliabilities(found, probs))
        faces, raw_faces = [], []
        keep_raw = self.raw or self.raw_frames is not None
        for box, ok, track in zip(boxes, found.judged, ids, strict=True):
            p: np.ndarray | None = next(readings) if ok else None
            r: float | None = next(reliabilities) if ok else None
            if p is not None:
                self._note_reading(track, p, r)
            if keep_raw and not (p is None and track is None):
                # for smooth_recording: unread faces of a track as weight 0
                raw_p, raw_r = (np.zeros(len(EMOTIONS)), 0.0) if p is None else (p, 1.0 if r is None else r)
                raw_faces.append(make_face(box, raw_p, track, raw_r))
            if self.raw:
                continue
            if self.smoother is not None and track is not None:
                weight = 0.0 if p is None else reading_weight(1.0 if r is None else r, cfg.reliability_power)
                vector = None if p is None else np.append(p, 1.0 if r is None else r)
                smoothed = self.smoother.update(track, now, vector, weight)
                if smoothed is None:
                    continue
                p = smoothed[: len(EMOTIONS)]
                r = None if self.reliability is None else float(smoothed[-1])
            if p is None:
                continue
            faces.append(make_face(box, p, track, r))
        area = max((b.area for b in boxes), default=0.0)
        if keep_raw:
            raw = fused_result(frame, raw_faces, area, cfg, read_only=True)
            if self.raw:
                return raw
            assert self.raw_frames is not None
            self.raw_frames.append(raw)
        return fused_result(frame, faces, area, cfg)


def valence_changes(config: PipelineConfig) -> ChangeModel | None:
    """Where a track's valence changes (None: the smoother runs across changes)."""
    return ChangeModel(VALENCE_SUM, config.smooth_change_penalty) if config.smooth_change_penalty > 0 else None
