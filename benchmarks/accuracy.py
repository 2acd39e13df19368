"""Accuracy of the engine on robot walkthroughs and on still photos of people held out of training.

    python -m benchmarks.accuracy                       # 8 walkthroughs (24 scenes), default vs paper
    python -m benchmarks.accuracy --videos 2 --model minixception
    python -m benchmarks.accuracy --ablation            # also each default re-derived on its own

Walkthroughs (benchmarks/synth.py): the robot walks up to 3 groups of 2-4 held-out people per
video (640x480, 15 fps, faces 22 -> 140 px), sweeping its camera across each group; one person
per group is hidden for 0.3-0.8 s and one changes expression mid-scene; MPEG-4, noise, blur,
light changes. Ground truth per face (box, label, person) and per frame is written beside each
video (walk_N.json). Scored: per-frame valence (a frame with a face in sight but no emotion is
wrong), per-face valence by true face height in 20-px bins (a missed face is wrong), scene and
video emotion, tracks per true person, how long an expression change takes to show, frames with
a face but no emotion.

Photos: ~1,000 held-out photos (faces-dev, plus faces-extra when present) analysed as a folder
(`analyze DIR`, which takes them as photos) and one by one; both 7-class and valence.

The default method reads with the default ensemble's held-out twin (benchmarks/models: the same
recipe trained without these people; the shipped weights were trained on everyone, these people
included). Everything goes to --out (default benchmarks/out/): accuracy.json, the videos and their
truth.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.fuse import predominant
from app.pipeline.protocols import EmotionClassifier, FaceDetector
from app.pipeline.run import analyze
from app.pipeline.schedule import Region
from app.pipeline.shares import Shares
from app.pipeline.sources import ImageSource, open_source
from app.pipeline.types import VALENCE_OF, VALENCES, Analysis, Face, FaceBox, Image, Valence
from app.training.data import Sample, split
from benchmarks.finetune import HELD_OUT, SPLIT_SEED
from benchmarks.shared import HELDOUT_DEFAULT, faces_dev, use_heldout_models
from benchmarks.synth import MOODS, FaceTruth, Person, Walkthrough, load_people, make_walkthrough

OUT = Path(__file__).resolve().parent / "out"
DEFAULT_FACES = faces_dev()
HEIGHT_BINS = (20, 40, 60, 80, 100, 120, 140)


def held_out(people: list[Person], *, keep: bool = True) -> list[Person]:
    """The people the fine-tuning never saw (the split of benchmarks/finetune.py); ``keep=False``:
    the others (the training side, e.g. to fit reliability)."""
    samples = [Sample(Path(p.file), p.label) for p in people]
    _, test = split(samples, HELD_OUT, SPLIT_SEED)
    names = {s.path.name for s in test}
    return [p for p in people if (p.file in names) is keep]


def walkthroughs(
    people: list[Person],
    n_videos: int,
    out: Path,
    *,
    prefix: str = "walk",
    seconds_per_group: float = 6.0,
    fps: float = 15.0,
    first: int = 1,
    noise_seed: int = 0,
    moods: str = "turns",
) -> list[Walkthrough]:
    """n videos of 3 groups each (numbers ``first``.., each its own seed), made once and reused
    (delete them to remake them; one made before its groups were set up at 15 fps is remade). The
    same seeds at another ``fps``: the same people, groups and scenes, filmed at that rate; with
    ``noise_seed`` (not 0) the same scenes with other per-frame noise; ``moods`` "random": groups
    whose moods are drawn at random, not in turns (synth.make_walkthrough; files ``walkmoods_*``)."""
    walks = []
    rate = "" if fps == 15.0 else f"_{fps:g}fps"
    rate += f"_noise{noise_seed}" if noise_seed else ""
    prefix += "moods" if moods == "random" else ""
    for v in range(first, first + n_videos):
        path = out / f"{prefix}_{v}_{seconds_per_group:g}s{rate}.mp4"
        walk = Walkthrough.read(path) if path.is_file() and path.with_suffix(".json").is_file() else None
        if walk is not None and not walk.current:
            print(f"{path.name}: made before the groups were set up as at 15 fps; made again", flush=True)
            walk = None
        walks.append(
            walk
            or make_walkthrough(
                people,
                path,
                groups=3,
                seed=1000 * v,
                seconds_per_group=seconds_per_group,
                fps=fps,
                noise_seed=noise_seed,
                moods=moods,
            )
        )
    return walks


def match(truth: Iterable[FaceTruth], boxes: list[FaceBox]) -> dict[str, int]:
    """Person -> index of the box that shows them: the nearest box centre inside their face."""
    pairs = []
    for t in truth:
        if not t.visible:
            continue
        cx, cy = t.x + t.w / 2, t.y + t.h / 2
        for i, b in enumerate(boxes):
            bx, by = b.x + b.w / 2, b.y + b.h / 2
            d = float(np.hypot(bx - cx, by - cy)) / t.h
            if d < 0.5:
                pairs.append((d, t.person, i))
    out: dict[str, int] = {}
    for _, person, i in sorted(pairs):
        if person not in out and i not in out.values():
            out[person] = i
    return out


@dataclass
class WalkScore:
    frames: int = 0  # frames with a face in sight
    frames_right: int = 0
    frames_no_emotion: int = 0
    faces_by_bin: Counter[int] = field(default_factory=Counter)
    faces_right_by_bin: Counter[int] = field(default_factory=Counter)
    scenes: int = 0
    scenes_right: int = 0
    scenes_found: int = 0
    videos: int = 0
    videos_right: int = 0
    tracks_per_person: list[int] = field(default_factory=list)  # distinct tracks of each person seen
    tracked: int = 0  # readings on a track
    untracked: int = 0  # readings of weak detections that matched no track (they start none)
    change_frames: list[float] = field(default_factory=list)  # frames until a change shows, per change
    changes: int = 0
    people_counted: list[tuple[int, int]] = field(default_factory=list)  # (true, counted) per true scene
    scene_share_errors: list[float] = field(default_factory=list)  # points, mean over the 3 valences, per scene
    video_share_errors: list[float] = field(default_factory=list)  # the same per recording
    #: (confidence, right) of every frame with a face in sight and a confidence, and of every scene
    #: and recording (span confidence): what benchmarks/calibration.py fits and scores
    frame_confidence: list[tuple[float, bool]] = field(default_factory=list)
    span_confidence: list[tuple[float, bool]] = field(default_factory=list)
    #: per scene and recording: (kind, true emotion, its emotion, flagged mixed, true shares %, its shares %)
    spans: list[tuple[str, str, str, bool, list[float], list[float]]] = field(default_factory=list)

    def add(self, analysis: Analysis, walk: Walkthrough) -> None:
        faces_of: dict[str, dict[int, Face]] = defaultdict(dict)  # person -> frame number -> reading
        for f, truth in zip(analysis.frames, walk.frames, strict=True):
            expected = truth.valence
            matched = match(truth.faces, [x.box for x in f.faces])
            for t in truth.faces:
                if not t.visible:
                    continue
                b = min(int(t.h) // 20 * 20, HEIGHT_BINS[-1])
                self.faces_by_bin[b] += 1
                i = matched.get(t.person)
                if i is not None:
                    faces_of[t.person][f.number] = f.faces[i]
                    self.faces_right_by_bin[b] += f.faces[i].valence is t.valence
            if expected is None:
                continue
            self.frames += 1
            self.frames_right += f.emotion is expected
            self.frames_no_emotion += f.emotion is None
            if f.confidence is not None:
                self.frame_confidence.append((f.confidence, f.emotion is expected))
        for readings in faces_of.values():
            tracks = {r.track for r in readings.values() if r.track is not None}
            self.untracked += sum(1 for r in readings.values() if r.track is None)
            self.tracked += sum(1 for r in readings.values() if r.track is not None)
            if tracks:
                self.tracks_per_person.append(len(tracks))
        self._changes(walk, faces_of)
        self._scenes(analysis, walk)

    def _changes(self, walk: Walkthrough, faces_of: dict[str, dict[int, Face]]) -> None:
        """Frames from a change until the person's reading has the new valence for 3 frames in a row
        (negative: it showed early, the two-sided smoother looking ahead); not counted if never."""
        for c in walk.changes:
            self.changes += 1
            after = VALENCE_OF[c.after]
            readings = faces_of.get(c.person, {})
            group = walk.frames[c.frame - 1].group
            last = max(f.number for f in walk.frames if f.group == group)
            start = max(1, c.frame - int(2 * walk.fps))
            run = 0
            for n in range(start, last + 1):
                face = readings.get(n)
                run = run + 1 if face is not None and face.valence is after else 0
                if run == 3 and n - 2 >= start:
                    self.change_frames.append(n - 2 - c.frame)
                    break

    def _scenes(self, analysis: Analysis, walk: Walkthrough) -> None:
        scene_of = analysis.scene_of()
        self.scenes_found += len(analysis.scenes)
        groups = sorted({f.group for f in walk.frames})
        for g in groups:
            members = [f for f in walk.frames if f.group == g]
            truth = _predominant(f.valence for f in members)
            scenes = [scene_of[f.number - 1] for f in members]
            majority = Counter(scenes).most_common(1)[0][0]
            scene = analysis.scenes[majority - 1]
            self.scenes += 1
            self.scenes_right += scene.emotion is truth
            self.people_counted.append((len(members[0].faces), scene.people))
            if scene.shares is not None:
                self.scene_share_errors.append(share_error(scene.shares, [f.valence for f in members]))
                self._span("scene", truth, scene.emotion, scene.shares, [f.valence for f in members])
            if scene.confidence is not None:
                self.span_confidence.append((scene.confidence, scene.emotion is truth))
        self.videos += 1
        truth = _predominant(f.valence for f in walk.frames)
        self.videos_right += analysis.emotion is truth
        if analysis.shares is not None:
            self.video_share_errors.append(share_error(analysis.shares, [f.valence for f in walk.frames]))
            self._span("recording", truth, analysis.emotion, analysis.shares, [f.valence for f in walk.frames])
        if analysis.confidence is not None:
            self.span_confidence.append((analysis.confidence, analysis.emotion is truth))

    def _span(
        self, kind: str, truth: Valence | None, got: Valence | None, shares: Shares, valences: list[Valence | None]
    ) -> None:
        true = [round(100 * t, 1) for t in true_shares(valences)]
        mine = [round(100 * shares.share(v), 1) for v in VALENCES]
        self.spans.append((kind, str(truth), str(got), shares.mixed, true, mine))

    def mixed_summary(self) -> dict[str, str]:
        """Of the scenes and recordings: how many are flagged mixed, and how many of the others are right."""
        out = {}
        for kind in ("scene", "recording"):
            rows = [r for r in self.spans if r[0] == kind]
            clear = [r for r in rows if not r[3]]
            out[f"{kind}s_mixed"] = f"{len(rows) - len(clear)}/{len(rows)}"
            out[f"{kind}s_right_not_mixed"] = f"{sum(1 for r in clear if r[1] == r[2])}/{len(clear)}"
        return out

    def summary(self, fps: float) -> dict[str, object]:
        by_bin = {
            f"{b}-{b + 19}" if b < HEIGHT_BINS[-1] else f"{b}+": round(self.faces_right_by_bin[b] / n, 3)
            for b in sorted(self.faces_by_bin)
            if (n := self.faces_by_bin[b])
        }
        shown = np.asarray(self.change_frames, dtype=float)
        return {
            "frame_valence_acc": round(self.frames_right / max(1, self.frames), 4),
            "frames_with_face": self.frames,
            "frames_no_emotion": self.frames_no_emotion,
            "face_valence_acc_by_height": by_bin,
            "face_counts_by_height": {str(b): self.faces_by_bin[b] for b in sorted(self.faces_by_bin)},
            "scenes_right": f"{self.scenes_right}/{self.scenes}",
            "scenes_found": self.scenes_found,
            "videos_right": f"{self.videos_right}/{self.videos}",
            "tracks_per_person": round(float(np.mean(self.tracks_per_person)), 3) if self.tracks_per_person else None,
            "untracked_readings": f"{self.untracked}/{self.tracked + self.untracked}",
            "changes_shown": f"{len(shown)}/{self.changes}",
            "change_median_s": round(float(np.median(shown)) / fps, 2) if len(shown) else None,
            "change_p90_s": round(float(np.percentile(shown, 90)) / fps, 2) if len(shown) else None,
            "people_right": sum(t == c for t, c in self.people_counted),
            "scene_share_mae": _mean(self.scene_share_errors),
            "video_share_mae": _mean(self.video_share_errors),
            "frame_ece": ece(self.frame_confidence),
            "span_ece": ece(self.span_confidence),
        }


def _mean(values: Sequence[float]) -> float | None:
    return round(float(np.mean(values)), 2) if values else None


def true_shares(valences: Iterable[Valence | None]) -> tuple[float, float, float]:
    """The true (positive, neutral, negative) shares of the frames with a face in sight."""
    counts = Counter(v for v in valences if v is not None)
    n = sum(counts.values())
    return (
        (counts[Valence.POSITIVE] / n, counts[Valence.NEUTRAL] / n, counts[Valence.NEGATIVE] / n) if n else (0.0,) * 3  # type: ignore[return-value]
    )


def share_error(shares: Shares, truth: Iterable[Valence | None]) -> float:
    """Mean absolute error, in points, of a span's valence shares against the true frames' shares."""
    true = true_shares(truth)
    return float(np.mean([abs(100 * shares.share(v) - 100 * t) for v, t in zip(VALENCES, true, strict=True)]))


def ece(pairs: Sequence[tuple[float, bool]], bins: int = 10) -> float | None:
    """Expected calibration error: |accuracy - mean confidence| in equal-width bins, weighted by size."""
    if not pairs:
        return None
    conf = np.asarray([c for c, _ in pairs], dtype=np.float64)
    right = np.asarray([r for _, r in pairs], dtype=np.float64)
    which = np.minimum((conf * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        inside = which == b
        if inside.any():
            total += inside.sum() * abs(right[inside].mean() - conf[inside].mean())
    return round(total / len(pairs), 4)


def _predominant(valences: Iterable[Valence | None]) -> Valence | None:
    """The true emotion of a span: the predominant valence of its frames with a face, each once
    (the paper's rule; frames' own truth fuses their faces as the engine does, polar faces 1.5x)."""
    return predominant([v for v in valences if v is not None], polar_weight=1.0)


def score_walks(
    walks: list[Walkthrough], config: PipelineConfig, detector: FaceDetector, classifier: EmotionClassifier
) -> dict[str, object]:
    score = WalkScore()
    for walk in walks:
        score.add(analyze(open_source(walk.path), config, detector, classifier), walk)
    return score.summary(walks[0].fps)


class _MemoDetector:
    """The same detector's answers for the same picture, computed once (ablations of later stages
    re-run the pipeline on the same videos)."""

    def __init__(self, inner: FaceDetector) -> None:
        self.inner = inner
        self.name = getattr(inner, "name", "detector")
        self._seen: dict[bytes, list[FaceBox]] = {}

    def detect(self, image: Image) -> list[FaceBox]:
        return self._memo(image, "frame", self.inner.detect)

    def detect_near(self, image: Image, expected: FaceBox) -> list[FaceBox]:
        near = getattr(self.inner, "detect_near", None)
        if near is None:
            return []
        return self._memo(image, f"near {expected}", lambda im: list(near(im, expected)))

    def detect_far(self, image: Image) -> list[FaceBox]:
        return self._memo(image, "far", getattr(self.inner, "detect_far", self.inner.detect))

    def detect_plain(self, image: Image) -> list[FaceBox]:
        return self._memo(image, "plain", getattr(self.inner, "detect_plain", self.inner.detect))

    def detect_regions(self, image: Image, regions: Sequence[Region]) -> list[FaceBox]:
        find = getattr(self.inner, "detect_regions", None)
        if find is None:
            return []
        return self._memo(image, f"regions {regions}", lambda im: list(find(im, regions)))

    def _memo(self, image: Image, kind: str, find: Callable[[Image], list[FaceBox]]) -> list[FaceBox]:
        key = hashlib.blake2b(image.tobytes() + kind.encode(), digest_size=16).digest()
        if key not in self._seen:
            self._seen[key] = find(image)
        return list(self._seen[key])


class _MemoClassifier:
    """The same model's probabilities for the same crop, computed once."""

    def __init__(self, inner: EmotionClassifier) -> None:
        self.inner = inner
        self.name = getattr(inner, "name", "classifier")
        self.labels = getattr(inner, "labels", None)
        self.batch_size = inner.batch_size
        self._seen: dict[bytes, np.ndarray] = {}

    def predict(self, crops: Sequence[Image]) -> np.ndarray:
        keys = [
            hashlib.blake2b(np.ascontiguousarray(c).tobytes() + str(c.shape).encode(), digest_size=16).digest()
            for c in crops
        ]
        todo = [i for i, k in enumerate(keys) if k not in self._seen]
        if todo:
            for i, row in zip(todo, self.inner.predict([crops[i] for i in todo]), strict=True):
                self._seen[keys[i]] = row
        return np.asarray([self._seen[k] for k in keys]).reshape(len(crops), -1)


class Engines:
    """Detectors and classifiers shared by the runs (memoised: each picture is detected once per
    detector setting, each crop classified once per model)."""

    def __init__(self) -> None:
        self._detectors: dict[tuple[object, ...], _MemoDetector] = {}
        self._classifiers: dict[str, _MemoClassifier] = {}

    def detector(self, c: PipelineConfig) -> FaceDetector:
        key = (
            c.detector,
            c.detect_max_side,
            c.score_threshold,
            c.min_face_px,
            c.far_search_scale,
            c.far_search_below_px,
            c.track_look_px,
        )
        if key not in self._detectors:
            self._detectors[key] = _MemoDetector(make_detector(c))
        return self._detectors[key]

    def classifier(self, c: PipelineConfig) -> EmotionClassifier:
        if c.model not in self._classifiers:
            self._classifiers[c.model] = _MemoClassifier(make_classifier(c.model))
        return self._classifiers[c.model]


# --- walkthroughs of every person: the folds of benchmarks/crossval.py ---------------------------


def score_crossval(
    cv_json: Path,
    faces: Path,
    videos_per_fold: int,
    out: Path,
    default: PipelineConfig,
    *,
    baselines: Sequence[str] = ("faceapi", "minixception"),
    ensemble_with: Sequence[str] = ("minixception",),
    seconds_per_group: float = 6.0,
) -> dict[str, dict[str, object]]:
    """Walkthroughs made of each fold's faces-dev people, read by the model that fold trained
    (it never saw them) and, for comparison, by zero-shot models; scores pooled over the folds."""
    cv = json.loads(cv_json.read_text())
    fold_of: dict[str, int] = cv["fold_of_person"]
    people = load_people(faces)
    walks_of: dict[int, list[Walkthrough]] = {}
    for run in cv["folds"]:
        k = int(run["fold"])
        mine = [p for p in people if fold_of.get(Sample(Path(p.file), p.label).group) == k]
        walks_of[k] = walkthroughs(mine, videos_per_fold, out, prefix=f"cv{k}", seconds_per_group=seconds_per_group)
    engines = Engines()
    results: dict[str, dict[str, object]] = {}
    # None: the fold's model; "+m": the fold's model in an ensemble with m; else a zero-shot model
    models = {"fine-tuned (the fold's model)": None} | {f"fine-tuned + {m}": f"+{m}" for m in ensemble_with}
    models |= {name: name for name in baselines}
    for title, name in models.items():
        total = WalkScore()
        for run in cv["folds"]:
            fold_model = str(run["model"])
            model = fold_model if name is None else (fold_model + name if name.startswith("+") else name)
            config = replace(default, model=model)
            for walk in walks_of[int(run["fold"])]:
                total.add(
                    analyze(open_source(walk.path), config, engines.detector(config), engines.classifier(config)), walk
                )
        results[title] = total.summary(next(iter(walks_of.values()))[0].fps)
    return results


# --- still photos ------------------------------------------------------------------------------


def held_out_photos(faces_dirs: list[Path], limit: int) -> list[Person]:
    people: list[Person] = []
    for d in faces_dirs:
        if (d / "labels.csv").is_file():
            people += [replace(p, file=str(d / "images" / p.file)) for p in held_out(load_people(d))]
    rng = np.random.default_rng(7)
    order = rng.permutation(len(people))[:limit]
    return [people[i] for i in sorted(order)]


def photo_answer(faces: tuple[Face, ...]) -> Face | None:
    return max(faces, key=lambda f: f.box.area) if faces else None


def score_photos(
    photos: list[Person], config: PipelineConfig, detector: FaceDetector, classifier: EmotionClassifier, work: Path
) -> dict[str, object]:
    """The biggest face of each photo, read through `analyze DIR` and through each photo alone."""
    folder = work / "heldout-photos"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    by_name = {f"{i:04d}_{Path(p.file).name}": p for i, p in enumerate(photos)}  # unique across folders
    for name, p in by_name.items():
        (folder / name).symlink_to(Path(p.file).resolve())
    source = open_source(folder)
    as_folder = analyze(source, config, detector, classifier)
    folder_faces = {f.file: photo_answer(f.faces) for f in as_folder.frames}
    one_by_one = {
        name: photo_answer(analyze(ImageSource(folder / name), config, detector, classifier).frames[0].faces)
        for name in by_name
    }
    out: dict[str, object] = {"photos": len(photos), "folder_kind": source.info.kind}
    for name, answers in (("folder", folder_faces), ("one_by_one", one_by_one)):
        right7 = sum(1 for f, face in answers.items() if face is not None and face.label == by_name[f].label)
        rightv = sum(1 for f, face in answers.items() if face is not None and face.valence is by_name[f].valence)
        out[name] = {
            "acc7": round(right7 / len(photos), 4),
            "acc_valence": round(rightv / len(photos), 4),
            "no_face": sum(1 for face in answers.values() if face is None),
        }
    return out


# --- the runs ------------------------------------------------------------------------------------


def photo_ablation(default: PipelineConfig) -> dict[str, PipelineConfig]:
    """The defaults that change only how photos are read (a walkthrough never uses them)."""
    return {"no flip TTA on photos": replace(default, photo_flip_tta=False)}


def ablation(default: PipelineConfig) -> dict[str, PipelineConfig]:
    """Each default, changed on its own (the README's ablation table); the runs that reuse the
    default's detections come first, the ones that detect again last."""
    return {
        "no smoothing": replace(default, smooth_tau_s=0.0),
        "smoothing 0.5 s": replace(default, smooth_tau_s=0.5),
        "smoothing 1 s": replace(default, smooth_tau_s=1.0),
        "smoothing 3 s": replace(default, smooth_tau_s=3.0),
        "no gap filling (holes in a track stay holes)": replace(default, fill_gaps_s=0.0),
        "gap filling up to 1.5 s": replace(default, fill_gaps_s=1.5),
        "no change cuts (the kernel runs across changes)": replace(default, smooth_change_penalty=0.0),
        "no change cuts, smoothing 1 s (the default before)": replace(
            default, smooth_change_penalty=0.0, smooth_tau_s=1.0
        ),
        "change penalty 3": replace(default, smooth_change_penalty=3.0),
        "change penalty 8 (the default before 2026-12-25)": replace(default, smooth_change_penalty=8.0),
        "change penalty 12": replace(default, smooth_change_penalty=12.0),
        "forward smoothing only, no change cuts (live before)": replace(
            default, smooth_two_sided=False, smooth_change_penalty=0.0, smooth_tau_s=1.0
        ),
        "forward smoothing only (live)": replace(default, smooth_two_sided=False),
        "a live stream as answered (forward, far search at 1.5x)": replace(default.for_live(), smooth_two_sided=False),
        "a live stream as stored once it ends (both ways, far search at 1.5x)": default.for_live(),
        "no reliability (equal weights)": replace(default, reliability=False),
        "reliability power 1": replace(default, reliability_power=1.0),
        "reliability power 2": replace(default, reliability_power=2.0),
        "flip TTA on video frames (each face read mirrored too)": replace(default, flip_tta=True),
        "hard quality gate (24 px, sharpness 60)": replace(default, min_judge_px=24, min_sharpness=60.0),
        "track age 0.5 s": replace(default, track_max_age_s=0.5),
        "detection on every frame": replace(default, max_detects_per_s=0.0),
        "detection and reading on every frame": replace(default, max_detects_per_s=0.0, max_reads_per_s=0.0),
        "crop margin 0.2 on video frames": replace(default, frame_crop_margin=0.2),
        "crop margin 0.1 on video frames": replace(default, frame_crop_margin=0.1),
        "detector score 0.6, faces from 20 px (the old defaults)": replace(
            default, score_threshold=0.6, min_face_px=20
        ),
        "detection at 512 px": replace(default, detect_max_side=512),
        "no far-face search": replace(default, far_search_scale=0.0),
        "scene and video weighted (confidence, polar 1.5x; the rule before)": replace(default, scene_rule="weighted"),
        "scene and video weighted, every frame the same confidence (polar 1.5x)": replace(
            default, scene_rule="weighted", weigh_frames_by_confidence=False
        ),
        "no tracking gate floor": replace(default, track_min_gate_px=0.0),
        "tracking gate floor 48 px": replace(default, track_min_gate_px=48.0),
        "far-face search at 1.5x (what a live stream gets)": replace(default, far_search_scale=1.5),
        "far-face search below 30 px": replace(default, far_search_below_px=30),
        "no second look for missed tracked faces": replace(default, track_look_px=0),
        "weak untracked faces kept at any size": replace(default, untracked_weak_max_px=0),
        "weak untracked faces dropped at any size": replace(default, untracked_weak_max_px=1),
        "scene blocks by their biggest face (max)": replace(default, scene_block_stat="max"),
        "second look at 64 px": replace(default, track_look_px=64),
        "second look at 128 px": replace(default, track_look_px=128),
        # the speed issue's changes (benchmarks/robot_speed.py measures their cost)
        "speed: whole-frame far search at most 3/s, regions around tracks between": replace(
            default, far_frame_per_s=3.0
        ),
        "speed: detection at most 7.5/s": replace(default, max_detects_per_s=7.5),
        "speed: stable reliable tracks read at most 5/s": replace(default, stable_reads_per_s=5.0),
        "speed: stable reliable tracks read at most 7.5/s": replace(default, stable_reads_per_s=7.5),
        "speed: whole-frame far search on every frame that calls for it (the default before)": replace(
            default, far_frame_every=1
        ),
        "speed: whole-frame far search on at most every 4th frame, regions between": replace(
            default, far_frame_every=4
        ),
        "speed: far search of the scaled-up frame on one thread": replace(default, detector_far_threads=0),
        "speed: all three": replace(default, far_frame_per_s=3.0, max_detects_per_s=7.5, stable_reads_per_s=5.0),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES, help="faces-dev folder (labels.csv, images/)")
    parser.add_argument("--videos", type=int, default=8, help="walkthroughs of 3 groups each (default 8: 24 scenes)")
    parser.add_argument(
        "--model",
        default=HELDOUT_DEFAULT,
        help="emotion model of the default method (default: the default's held-out twin, benchmarks/models)",
    )
    parser.add_argument(
        "--first-video",
        type=int,
        default=1,
        metavar="K",
        help="number the walkthroughs from K (each number its own seed: --first-video 9 --videos 8 is a new set)",
    )
    parser.add_argument("--seconds-per-group", type=float, default=6.0, help="length of each group's walk-up")
    parser.add_argument("--fps", type=float, default=15.0, help="frame rate of the walkthroughs (default 15)")
    parser.add_argument(
        "--noise-seed",
        type=int,
        default=0,
        metavar="K",
        help="the same walkthroughs (people, groups, scenes) with the per-frame shake, noise and light drawn from "
        "another seed K: how much those draws alone move the figures",
    )
    parser.add_argument(
        "--moods",
        choices=MOODS,
        default="turns",
        help="the groups' moods: taking turns (each walkthrough has a smiling, a negative and a neutral group) or "
        "drawn at random (recordings whose predominant emotion differs)",
    )
    parser.add_argument("--photos", type=int, default=1000, help="held-out photos to read (0: skip the photo part)")
    parser.add_argument(
        "--crossval",
        type=Path,
        default=None,
        help="a benchmarks/crossval.py result: also walkthroughs of each fold's people, read by that fold's model",
    )
    parser.add_argument("--ablation", action="store_true", help="also score each default changed on its own")
    parser.add_argument(
        "--only", nargs="+", default=None, metavar="WORDS", help="with --ablation: only the rows whose name holds one"
    )
    parser.add_argument("--no-paper", action="store_true", help="skip the paper's method")
    parser.add_argument("--out", type=Path, default=OUT, help="where videos, truth and accuracy.json go")
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        parser.error(f"{args.faces}: no labels.csv here; give the faces-dev folder with --faces")
    args.out.mkdir(parents=True, exist_ok=True)
    use_heldout_models()
    default = PipelineConfig.for_method("default", model=args.model)
    configs = {"default": default}
    if not args.no_paper:
        configs["paper"] = PipelineConfig.for_method("paper")
    if args.ablation:
        rows = ablation(default)
        configs |= {k: v for k, v in rows.items() if not args.only or any(w in k for w in args.only)}
    report: dict[str, object] = {"model": default.model, "videos": args.videos}
    runs: dict[str, object] = {}
    if args.videos:
        people = held_out(load_people(args.faces))
        walks = walkthroughs(
            people,
            args.videos,
            args.out,
            seconds_per_group=args.seconds_per_group,
            fps=args.fps,
            first=args.first_video,
            noise_seed=args.noise_seed,
            moods=args.moods,
        )
        frames = sum(len(w.frames) for w in walks)
        print(f"walkthroughs of held-out people: {args.videos} videos x 3 groups, {frames} frames at {args.fps:g} fps")
        engines = Engines()
        for name, config in configs.items():
            r = score_walks(walks, config, engines.detector(config), engines.classifier(config))
            runs[name] = r
            print(
                f"  {name:<48} per-frame {r['frame_valence_acc']:.1%}  no emotion {r['frames_no_emotion']:>4}  "
                f"scenes {r['scenes_right']} (cut {r['scenes_found']})  videos {r['videos_right']}  "
                f"share error scene {r['scene_share_mae']} / video {r['video_share_mae']} points  "
                f"ECE frame {r['frame_ece']} span {r['span_ece']}  "
                f"tracks/person {r['tracks_per_person']}  "
                f"change {r['change_median_s']} s ({r['changes_shown']})  by height {r['face_valence_acc_by_height']}",
                flush=True,
            )
    report["walkthroughs"] = runs
    if args.crossval:
        cv = score_crossval(args.crossval, args.faces, max(1, args.videos // 4), args.out, default)
        report["crossval_walkthroughs"] = cv
        for name, r in cv.items():
            print(
                f"  cross-validated walkthroughs, {name:<30} per-frame {r['frame_valence_acc']:.1%}  "
                f"scenes {r['scenes_right']}  videos {r['videos_right']}  by height {r['face_valence_acc_by_height']}",
                flush=True,
            )
    if args.photos:
        photos = held_out_photos([args.faces, args.faces.parent / "faces-extra"], args.photos)
        detector, classifier = make_detector(default), make_classifier(default.model)
        photo_configs = {"default": default}
        if args.ablation:
            rows = photo_ablation(default)
            photo_configs |= {k: v for k, v in rows.items() if not args.only or any(w in k for w in args.only)}
        for name, config in photo_configs.items():
            r = score_photos(photos, config, detector, classifier, args.out)
            report["photos" if name == "default" else f"photos, {name}"] = r
            print(f"held-out photos, {name} ({r['photos']}; the folder read as {r['folder_kind']}): {r}", flush=True)
    (args.out / "accuracy.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out / 'accuracy.json'}")


if __name__ == "__main__":
    main()
