"""The engine's settings, one frozen value handed to every stage."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from enum import StrEnum

from app.pipeline.appearance import AppearancePolicy
from app.pipeline.models import DEFAULT_MODEL
from app.pipeline.schedule import FarPolicy, ReadPolicy
from app.pipeline.track import TrackerSettings


class Method(StrEnum):
    DEFAULT = "default"  # YuNet, tracking, temporal smoothing, quality filter
    PAPER = "paper"  # Quiroz et al. 2022: Viola-Jones, no tracking or smoothing, predominant fusion


class Fusion(StrEnum):
    PREDOMINANT = "predominant"
    AREA = "area"
    MEAN = "mean"


#: the keys of :meth:`PipelineConfig.summary`, in the JSON contract's ``settings`` block; a job
#: (the REST API, the dashboard's forms) may set each of them
SUMMARY_KEYS = (
    "beta",
    "detector",
    "model",
    "fusion",
    "method",
    "smooth_tau_s",
    "smooth_change_penalty",
    "scene_rule",
)


class SceneRule(StrEnum):
    """How a scene's and a recording's emotion is read from its frames."""

    #: the paper's rule: the predominant valence of the frames with a face, each frame once
    FRAMES = "frames"
    #: each frame weighs its fused confidence and a polar frame 1.5x a neutral one (the default
    #: before issue 25; it leans to the most confidently read class, happy)
    WEIGHTED = "weighted"


class DetectorName(StrEnum):
    YUNET = "yunet"
    HAAR = "haar"


@dataclass(frozen=True, slots=True)
class PipelineConfig:
    """Every knob of the engine. Build one with :meth:`for_method`, then override."""

    #: default (this engine) or paper (Quiroz et al. 2022: for_method sets the paper's values)
    method: Method = Method.DEFAULT
    #: the face detector: yunet, or haar (Viola-Jones, the paper's)
    detector: DetectorName = DetectorName.YUNET
    #: faceapi-ft+minixception-ft+facerec-ft: an ensemble of the face-api.js network fine-tuned
    #: whole (on faces-dev + faces-extra), the FER2013 mini-Xception with its head fine-tuned
    #: (faces-dev) and a linear head on the face recognition network's early layers; the recipe
    #: chosen by measurement on held-out people's photos and walkthroughs (docs/benchmarks/reader.md,
    #: with twins trained without them), then trained on every person. The paper's method keeps
    #: the original FER2013 weights.
    model: str = DEFAULT_MODEL
    fusion: Fusion = Fusion.PREDOMINANT
    #: Frames per block of frames (BOF) for scene segmentation (the paper's beta).
    beta: int = 10
    #: Fraction the biggest face must shrink between blocks to cut a scene (0 = the paper's rule).
    scene_min_drop: float = 0.25
    #: Blocks are compared by the median of their frames' biggest face ("median"; robust to one
    #: frame's spike) or by their biggest face ("max", the paper's).
    scene_block_stat: str = "median"
    #: Weight of a positive or negative face against a neutral one in predominant fusion.
    polar_weight: float = 1.5
    #: Scene and video emotion: "frames" (default) the predominant valence of the frames with a
    #: face, each counting once (the paper's rule; a frame majority beat the weighting on held-out
    #: walkthroughs, docs/benchmarks/group-emotion.md); "weighted" each frame weighs its
    #: fuse.frame_weight (``weigh_frames_by_confidence``) and a polar frame ``polar_weight`` times a neutral.
    scene_rule: SceneRule = SceneRule.FRAMES
    #: A scene's and a recording's confidence (how likely its emotion is right) is the share of its
    #: frames with a face that have that emotion, through a logistic map ``1 / (1 + exp(-(a *
    #: share + b)))`` fitted on held-out walkthroughs (benchmarks/calibration.py); (0, 0): the raw
    #: share. Spans under shares.LOW_CONFIDENCE are marked as read with low confidence. Fitted on
    #: 12 scenes and recordings of half the held-out people, it took the calibration error of the
    #: other half's from 0.20 to 0.12 (docs/benchmarks/group-emotion.md; few spans: a rough map).
    span_calibration: tuple[float, float] = (4.7598, -2.5003)
    #: A frame's confidence (how likely its emotion is right) is the fused mass of its emotion
    #: through the logistic map ``1 / (1 + exp(-(a * mass + b)))`` fitted on walkthroughs of half
    #: the held-out people at 15 and 30 fps (benchmarks/calibration.py); (0, 0): the mass itself.
    #: On the other half's it took the calibration error from 0.30 (the figure frames carried
    #: before, fuse.frame_weight) to 0.089 (docs/benchmarks/group-emotion.md; the default reader
    #: with the face recognition head).
    frame_calibration: tuple[float, float] = (5.3952, -1.9144)
    #: With ``scene_rule="weighted"``: each frame weighs fuse.frame_weight (the mean of its faces'
    #: reliability times mass; False: every frame with a face counts the same).
    weigh_frames_by_confidence: bool = True
    #: Where YuNet runs: "onnxruntime" (default; the same faces as OpenCV's, to 0.001 px, in less
    #: than half the CPU, docs/benchmarks/speed.md) or "opencv" (``cv2.FaceDetectorYN``, as before).
    detector_runtime: str = "onnxruntime"
    #: Detector score threshold (YuNet) and the smallest face side in pixels that is kept.
    score_threshold: float = 0.4
    min_face_px: int = 16
    #: Frames are scaled so their longer side is at most this before detection (0: never).
    detect_max_side: int = 640
    #: Far-face search (YuNet): when no face found is ``far_search_below_px`` tall or more, the
    #: frame is searched again scaled up ``far_search_scale`` times (0: never), where faces of
    #: 20-30 px are found that YuNet misses at their own size (docs/benchmarks/group-emotion.md). A live
    #: stream, which must keep up with its camera, searches at most ``live_far_search_scale``
    #: times (the 2x search reads better and costs a quarter more on footage of far groups).
    far_search_scale: float = 2.0
    live_far_search_scale: float = 1.5
    far_search_below_px: int = 40
    #: The whole frame is searched for far faces at most ``far_frame_per_s`` times a second (0: on
    #: every frame that calls for it); on the frames between, a frame tracking faces under
    #: ``far_search_below_px`` is searched only around them, ``far_region_pad`` face heights on
    #: each side of where their tracks expect them (app/pipeline/schedule.py).
    far_frame_per_s: float = 0.0
    far_region_pad: float = 1.5
    #: ...and on at most every ``far_frame_every``-th frame (1: every frame that calls for it). 2
    #: (the default): on held-out walkthroughs every other frame read more frames right than every
    #: frame (15 fps 76.2% against 74.5%, 30 fps 74.5% against 73.8%) at half the search's cost
    #: (docs/benchmarks/speed.md); every fourth frame read fewer at 30 fps.
    far_frame_every: int = 2
    #: ONNX Runtime threads for YuNet on inputs bigger than a 640x480 frame (the far search's
    #: frame scaled up): the classifier's core is often idle meanwhile. The same faces either way.
    detector_far_threads: int = 2
    #: Relative margin added around a face box before it is cropped for the classifier: on still
    #: photos (and in the training tools) ``crop_margin``; on video frames ``frame_crop_margin``
    #: (the bare box reads best there, a 0.2 margin best on photos: both measured, docs/changelog.md).
    crop_margin: float = 0.2
    frame_crop_margin: float = 0.0
    #: Read each face a second time mirrored and average the two readings (horizontal-flip
    #: test-time augmentation): on still photos (``photo_flip_tta``), where time is no object, it
    #: reads held-out people a point better; on video frames (``flip_tta``) it doubles the
    #: classifier's work (docs/benchmarks/group-emotion.md).
    photo_flip_tta: bool = True
    flip_tta: bool = False
    #: Tracking (the Kalman tracker of track.py): detections at or above ``track_high_score`` are
    #: matched first and may start tracks; a track unseen for ``track_max_age_s`` seconds ends; a match
    #: needs the centre within ``track_max_centre_dist`` face heights of the prediction (plus
    #: ``track_centre_dist_per_s`` per second unseen) and heights within ``track_max_scale_change``x.
    tracking: bool = True
    track_high_score: float = 0.6
    #: A weaker detection that continues no track is read on its own (far faces score low) only if
    #: under this many pixels tall: a bigger one is more often background texture (0: always read).
    untracked_weak_max_px: int = 40
    track_max_age_s: float = 1.5
    track_max_centre_dist: float = 0.9
    track_centre_dist_per_s: float = 1.5
    track_max_scale_change: float = 1.6
    track_min_gate_px: float = 32.0
    #: Smoothing of each track's readings: time constant in seconds (0 = off), two-sided over a
    #: recording (live streams: the forward half), each reading weighted by reliability ** power.
    smooth_tau_s: float = 2.0
    smooth_two_sided: bool = True
    #: Where a track's valence changes, the smoother restarts (app/pipeline/smooth.py: a Viterbi path
    #: over the three valences): the evidence (reliability-weighted log-likelihood) a switch needs.
    #: Higher: fewer, later switches. 0: off (the kernel runs across changes). 4: the smallest penalty
    #: that cuts at most 0.5 times a track-minute where nothing changed, on half A of the held-out
    #: people (docs/benchmarks/changes.md); 8 before 2026-12-25.
    smooth_change_penalty: float = 4.0
    #: Where a track's *person* changes (two people passing through one place), the smoother
    #: restarts and the rest of the track becomes a new person (app/pipeline/appearance.py): each
    #: track's face is described (a face-recognition descriptor, app/pipeline/identity.py) at most
    #: every ``identity_every_s`` seconds (0: off) when at least ``identity_min_px`` tall, and the
    #: track is cut where the mean descriptors before and after lie more than
    #: ``identity_threshold`` apart (``identity_min_side`` samples each side at least).
    #: Recordings only (the two-sided pass; not live streams, nor their final pass).
    identity_every_s: float = 0.5
    identity_min_px: float = 32.0
    identity_threshold: float = 0.6
    identity_min_side: int = 2
    #: Each person's own baseline (app/pipeline/baseline.py): before a track is smoothed, its
    #: readings' neutral/negative boundary is moved by the person's resting expression, estimated
    #: from the track itself (no labels), by at most ``baseline_max_shift`` in log-odds (0: off).
    #: Forward on a live stream, over the whole track for a recording.
    baseline_max_shift: float = 0.0
    #: A hole of at most this many seconds between two readings of a track (the detector missed a
    #: far or turning face for a few frames) is filled by the two-sided pass: box and smoothed
    #: reading interpolated in time (app/pipeline/gaps.py; 0: off). Recordings and a live
    #: stream's stored final pass, not its live answer.
    fill_gaps_s: float = 0.6
    reliability_power: float = 4.0
    #: Give each reading a reliability (app/pipeline/reliability.py) and weigh faces by it in fusion.
    reliability: bool = True
    #: Frame rate assumed for sources without times (image folders), for tracking and smoothing.
    default_fps: float = 15.0
    #: Faces smaller than this (pixels) or whose normalised Laplacian variance is below
    #: ``min_sharpness`` are too small or blurred to judge: they keep their track's last reading.
    min_judge_px: int = 0
    min_sharpness: float = 0.0
    #: A tracked face is read at most this many times a second (0: on every frame); between reads
    #: it takes its track's smoothed reading. Expressions change over tenths of a second and the
    #: smoother's time constant is a second, so 15 reads a second lose nothing measurable while
    #: halving the classifier's work on 30 fps video (docs/benchmarks/speed.md).
    max_reads_per_s: float = 15.0
    #: A track whose last ``stable_after`` readings had one valence, each with reliability at
    #: least ``stable_reliability``, is read at most ``stable_reads_per_s`` times a second (0: as
    #: often as any other): its smoothed reading would barely move.
    stable_reads_per_s: float = 0.0
    stable_after: int = 3
    stable_reliability: float = 0.8
    #: Faces are detected at most this many times a second (0: on every frame); on the frames
    #: between, each track seen at the last detection is shown where its Kalman filter predicts it,
    #: with its smoothed reading (as Frigate's detect fps). Needs tracking and smoothing (else
    #: every frame; likewise ``max_reads_per_s``).
    #: At 15 a second a 30 fps recording is detected every other frame (docs/benchmarks/speed.md).
    max_detects_per_s: float = 15.0
    #: A face tracked a moment ago that a detection misses is looked for again around where its
    #: track predicts it, that region scaled so the face is this many pixels tall (YuNet; 0: never).
    track_look_px: int = 96
    #: How many frames are classified together in one batch.
    batch_frames: int = 8

    @classmethod
    def for_method(cls, method: Method | str, **overrides: object) -> PipelineConfig:
        method = Method(method)
        if method is Method.PAPER:
            base = cls(
                method=method,
                detector=DetectorName.HAAR,
                model="minixception",
                fusion=Fusion.PREDOMINANT,
                tracking=False,
                smooth_tau_s=0.0,
                reliability=False,
                min_sharpness=0.0,
                min_judge_px=0,
                min_face_px=20,
                score_threshold=0.6,
                frame_crop_margin=0.2,
                photo_flip_tta=False,
                scene_min_drop=0.0,
                scene_block_stat="max",
                far_search_scale=0.0,
                track_look_px=0,
                weigh_frames_by_confidence=False,
            )
        else:
            base = cls(method=method)
        clean = {k: v for k, v in overrides.items() if v is not None}
        return replace(base, **clean)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        if self.beta < 1:
            raise ValueError(f"beta must be at least 1, got {self.beta}")
        if not self.smooth_tau_s >= 0:  # NaN too
            raise ValueError(f"smooth_tau_s must be 0 (off) or more seconds, got {self.smooth_tau_s}")
        if not self.smooth_change_penalty >= 0:
            raise ValueError(f"smooth_change_penalty must be 0 (off) or more, got {self.smooth_change_penalty}")
        if not self.identity_every_s >= 0:
            raise ValueError(f"identity_every_s must be 0 (off) or more seconds, got {self.identity_every_s}")
        if not self.identity_threshold > 0 or self.identity_min_side < 1:
            raise ValueError(
                f"identity_threshold must be above 0 and identity_min_side at least 1, got "
                f"{self.identity_threshold} and {self.identity_min_side}"
            )
        if not self.baseline_max_shift >= 0:
            raise ValueError(f"baseline_max_shift must be 0 (off) or more, got {self.baseline_max_shift}")
        if not self.fill_gaps_s >= 0:
            raise ValueError(f"fill_gaps_s must be 0 (off) or more seconds, got {self.fill_gaps_s}")
        if not self.track_max_age_s >= 0:
            raise ValueError(f"track_max_age_s must be 0 or more seconds, got {self.track_max_age_s}")
        if not self.max_reads_per_s >= 0:
            raise ValueError(f"max_reads_per_s must be 0 (every frame) or more, got {self.max_reads_per_s}")
        if not self.stable_reads_per_s >= 0:
            raise ValueError(f"stable_reads_per_s must be 0 (as other tracks) or more, got {self.stable_reads_per_s}")
        if not self.far_frame_per_s >= 0:
            raise ValueError(f"far_frame_per_s must be 0 (every frame) or more, got {self.far_frame_per_s}")
        if self.far_frame_every < 1:
            raise ValueError(f"far_frame_every must be 1 (every frame) or more, got {self.far_frame_every}")
        if self.detector_far_threads < 0:
            raise ValueError(f"detector_far_threads must be 0 (one session) or more, got {self.detector_far_threads}")
        if self.stable_after < 1:
            raise ValueError(f"stable_after must be 1 or more readings, got {self.stable_after}")
        if not self.max_detects_per_s >= 0:
            raise ValueError(f"max_detects_per_s must be 0 (every frame) or more, got {self.max_detects_per_s}")
        if not self.default_fps > 0:
            raise ValueError(f"default_fps must be positive, got {self.default_fps}")
        if self.scene_block_stat not in ("max", "median"):
            raise ValueError(f"scene_block_stat must be max or median, got {self.scene_block_stat!r}")
        if not 0.0 <= self.scene_min_drop < 1.0:
            raise ValueError(f"scene_min_drop must be in [0, 1), got {self.scene_min_drop}")
        if self.min_face_px < 0:
            raise ValueError(f"min_face_px must be 0 or more, got {self.min_face_px}")
        if not 0.0 <= self.score_threshold <= 1.0:
            raise ValueError(f"score_threshold must be in [0, 1], got {self.score_threshold}")
        if not (self.far_search_scale == 0 or self.far_search_scale > 1):
            raise ValueError(f"far_search_scale must be 0 (off) or more than 1, got {self.far_search_scale}")
        if self.track_look_px < 0:
            raise ValueError(f"track_look_px must be 0 (off) or more pixels, got {self.track_look_px}")
        if not self.polar_weight > 0:
            raise ValueError(f"polar_weight must be positive, got {self.polar_weight}")
        object.__setattr__(self, "method", Method(self.method))
        object.__setattr__(self, "detector", DetectorName(self.detector))
        object.__setattr__(self, "fusion", Fusion(self.fusion))
        object.__setattr__(self, "scene_rule", SceneRule(self.scene_rule))

    @property
    def smoothing(self) -> bool:
        return self.tracking and self.smooth_tau_s > 0

    def tracker_settings(self) -> TrackerSettings:
        return TrackerSettings(
            high_score=self.track_high_score,
            max_age_s=self.track_max_age_s,
            max_centre_dist=self.track_max_centre_dist,
            centre_dist_per_s=self.track_centre_dist_per_s,
            max_scale_change=self.track_max_scale_change,
            min_gate_px=self.track_min_gate_px,
        )

    def appearance_policy(self) -> AppearancePolicy | None:
        """How tracks are checked for a change of person (None: not checked; needs smoothing)."""
        if not self.smoothing or self.identity_every_s <= 0:
            return None
        return AppearancePolicy(
            self.identity_every_s, self.identity_min_px, self.identity_threshold, self.identity_min_side
        )

    def read_policy(self) -> ReadPolicy:
        """How often tracked faces are read (without smoothing: every face on every frame)."""
        if not self.smoothing:
            return ReadPolicy(per_s=0.0)
        return ReadPolicy(self.max_reads_per_s, self.stable_reads_per_s, self.stable_after, self.stable_reliability)

    def far_policy(self, fps: float) -> FarPolicy:
        """When and where to search for far faces on video of ``fps`` frames a second: the whole
        frame at most ``far_frame_per_s`` times a second and on every ``far_frame_every``-th frame
        (the stricter of the two), the regions around small faces between."""
        rates = [
            r for r in (self.far_frame_per_s, fps / self.far_frame_every if self.far_frame_every > 1 else 0) if r > 0
        ]
        return FarPolicy(float(self.far_search_below_px), min(rates, default=0.0), self.far_region_pad)

    def for_live(self) -> PipelineConfig:
        """A live stream: the far-face search no wider than ``live_far_search_scale``."""
        return replace(self, far_search_scale=min(self.far_search_scale, self.live_far_search_scale))

    def for_photos(self) -> PipelineConfig:
        """Unrelated photos: each one on its own (no tracks, so no smoothing across photos)."""
        return replace(
            self, tracking=False, smooth_tau_s=0.0, frame_crop_margin=self.crop_margin, flip_tta=self.photo_flip_tta
        )

    def summary(self) -> dict[str, str | int | float]:
        """The settings block of the JSON contract: what a user chooses (``SUMMARY_KEYS``), with
        the smoothing as it ran (0 where it did not: no tracks, as in the paper's method)."""
        return {
            "beta": self.beta,
            "detector": str(self.detector),
            "model": self.model,
            "fusion": str(self.fusion),
            "method": str(self.method),
            "smooth_tau_s": self.smooth_tau_s if self.smoothing else 0.0,
            "smooth_change_penalty": self.smooth_change_penalty if self.smoothing else 0.0,
            "scene_rule": str(self.scene_rule),
        }

    def as_dict(self) -> dict[str, object]:
        return {k: (str(v) if isinstance(v, StrEnum) else v) for k, v in asdict(self).items()}
