"""Synthetic "robot walks up to a group" videos made of the real faces-dev photos.

Each group of 2-4 people starts far away (small faces) and grows as the robot approaches;
then the next group appears small again. Every frame has ground truth: the group's valence
(the predominant valence of its members' labels) and the group (= the true scene).
Camera shake, brightness changes, sensor noise, occasional motion blur and MPEG-4 compression
make the classifier's per-frame answers flicker as they do on a real robot.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.fuse import predominant
from app.pipeline.types import VALENCE_OF, Valence

#: faces-dev label -> model label (contempt has no model label and is left out)
FACES_DEV_LABELS = {
    "anger": "angry",
    "disgust": "disgust",
    "fear": "fear",
    "happiness": "happy",
    "neutral": "neutral",
    "sadness": "sad",
    "surprise": "surprise",
}


@dataclass(frozen=True)
class Person:
    image: np.ndarray  # BGR, square, face centred
    label: str  # model label
    file: str = ""  # the faces-dev file name

    @property
    def valence(self) -> Valence:
        return VALENCE_OF[self.label]


@dataclass(frozen=True)
class Group:
    people: tuple[Person, ...]

    @property
    def valence(self) -> Valence:
        v = predominant([p.valence for p in self.people], polar_weight=1.5)
        assert v is not None
        return v


def load_people(faces_dir: Path, *, limit: int | None = None) -> list[Person]:
    with (faces_dir / "labels.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["emotion"].strip().lower() in FACES_DEV_LABELS]
    people = []
    for row in rows[:limit]:
        image = cv2.imread(str(faces_dir / "images" / row["image"]), cv2.IMREAD_COLOR)
        if image is None:
            continue
        h, w = image.shape[:2]
        side = min(h, w)
        y0, x0 = (h - side) // 2, (w - side) // 2
        label = FACES_DEV_LABELS[row["emotion"].strip().lower()]
        people.append(Person(image[y0 : y0 + side, x0 : x0 + side], label, row["image"]))
    return people


#: how the groups' moods are chosen: taking turns (positive, negative, neutral: every recording of
#: 3 groups has one of each) or at random (recordings whose moods differ: two sad groups and a
#: neutral one, three smiling ones...)
MOODS = ("turns", "random")


def make_groups(people: list[Person], n_groups: int, rng: np.random.Generator, moods: str = "turns") -> list[Group]:
    """Groups whose members mostly share one valence, the valences taking turns (or drawn at random)."""
    if moods not in MOODS:
        raise ValueError(f"moods is one of {MOODS}, got {moods!r}")
    by_valence: dict[Valence, list[Person]] = {v: [p for p in people if p.valence is v] for v in Valence}
    groups = []
    order = [Valence.POSITIVE, Valence.NEGATIVE, Valence.NEUTRAL]
    for g in range(n_groups):
        target = order[g % 3] if moods == "turns" else order[int(rng.integers(3))]
        size = int(rng.integers(2, 5))
        members = [by_valence[target][int(rng.integers(len(by_valence[target])))] for _ in range(size)]
        if size >= 3:  # one bystander of another valence, as in real groups
            other = order[(order.index(target) + 1) % 3]
            members[-1] = by_valence[other][int(rng.integers(len(by_valence[other])))]
        groups.append(Group(tuple(members)))
    return groups


def scene_background(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A muted, cluttered hall: soft colour patches, then frames, shelves and signs with edges."""
    base = rng.integers(40, 200, (height // 40 + 1, width // 40 + 1, 3)).astype(np.uint8)
    bg = cv2.GaussianBlur(cv2.resize(base, (width, height), interpolation=cv2.INTER_CUBIC), (0, 0), 6)
    gray = cv2.cvtColor(cv2.cvtColor(bg, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
    bg = cv2.addWeighted(bg, 0.35, gray, 0.65, 0)
    for _ in range(int(rng.integers(15, 30))):
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        w, h = int(rng.integers(10, 160)), int(rng.integers(10, 120))
        colour = tuple(int(c) for c in rng.integers(20, 235, 3))
        thickness = -1 if rng.random() < 0.5 else int(rng.integers(1, 5))
        cv2.rectangle(bg, (x, y), (x + w, y + h), colour, thickness)
    return cv2.GaussianBlur(bg, (3, 3), 0)


def paste_face(frame: np.ndarray, face: np.ndarray, cx: int, cy: int, angle: float) -> None:
    """Paste a square face photo centred at (cx, cy), rotated by ``angle`` degrees (a head tilt)."""
    side = face.shape[0]
    canvas = int(side * 1.42) + 2
    m = cv2.getRotationMatrix2D((side / 2, side / 2), angle, 1.0)
    m[:, 2] += (canvas - side) / 2
    rotated = cv2.warpAffine(face, m, (canvas, canvas))
    mask = cv2.warpAffine(np.full((side, side), 255, np.uint8), m, (canvas, canvas))
    x0, y0 = cx - canvas // 2, cy - canvas // 2
    fx0, fy0 = max(0, -x0), max(0, -y0)
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(frame.shape[1], x0 + canvas - fx0), min(frame.shape[0], y0 + canvas - fy0)
    if x1 <= x0 or y1 <= y0:
        return
    region = (slice(y0, y1), slice(x0, x1))
    src = (slice(fy0, fy0 + y1 - y0), slice(fx0, fx0 + x1 - x0))
    keep = mask[src] > 127
    frame[region][keep] = rotated[src][keep]


@dataclass(frozen=True)
class TruthFrame:
    number: int
    group: int  # 1-based: the true scene
    valence: Valence


def walk_frames(
    groups: list[Group],
    *,
    frames_per_group: int,
    size: tuple[int, int] = (640, 480),
    start_px: int = 40,
    end_px: int = 170,
    seed: int = 0,
    degrade: bool = True,
    tilt_deg: float = 12.0,
) -> Iterator[tuple[np.ndarray, TruthFrame]]:
    """Frames of the robot walking up to each group in turn, with the ground truth of each."""
    rng = np.random.default_rng(seed)
    width, height = size
    number = 0
    for gi, group in enumerate(groups, start=1):
        bg = scene_background(width, height, rng)
        n = len(group.people)
        slots = [(k + 0.5) / n for k in range(n)]
        heights = [0.45 + 0.08 * float(rng.standard_normal()) for _ in range(n)]
        tilts = [float(rng.normal(0, tilt_deg)) for _ in range(n)] if degrade else [0.0] * n
        for i in range(frames_per_group):
            number += 1
            t = i / max(1, frames_per_group - 1)
            side = int(start_px + (end_px - start_px) * t)
            frame = bg.copy()
            shake = rng.normal(0, 2.0, 2) if degrade else np.zeros(2)
            for person, sx, sy, tilt in zip(group.people, slots, heights, tilts, strict=True):
                face = cv2.resize(person.image, (side, side), interpolation=cv2.INTER_AREA)
                cx = int(width / 2 + (sx - 0.5) * min(width - side, side * n * 1.3) + shake[0])
                cy = int(height * sy + shake[1])
                wobble = float(rng.normal(0, 2.0)) if degrade else 0.0
                paste_face(frame, face, cx, cy, tilt + wobble)
            if degrade:
                frame = degrade_frame(frame, rng)
            yield frame, TruthFrame(number, gi, group.valence)


def degrade_frame(frame: np.ndarray, rng: np.random.Generator, noise: float = 6.0, light: float = 1.0) -> np.ndarray:
    gain = float(rng.uniform(1 - 0.25 * light, 1 + 0.2 * light))
    out = cv2.convertScaleAbs(frame, alpha=gain, beta=float(rng.uniform(-15, 15)) * light)
    if rng.random() < 0.15 * light:  # motion blur when the robot turns its head
        k = int(rng.integers(5, 13))
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2, :] = 1.0 / k
        out = cv2.filter2D(out, -1, kernel)
    if not noise:
        return out
    noise_px = rng.normal(0, noise, out.shape).astype(np.int16)
    return np.clip(out.astype(np.int16) + noise_px, 0, 255).astype(np.uint8)


def write_video(frames: Iterator[tuple[np.ndarray, TruthFrame]], path: Path, fps: float = 30.0) -> list[TruthFrame]:
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = None
    truth = []
    for image, t in frames:
        if writer is None:
            h, w = image.shape[:2]
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
        writer.write(image)
        truth.append(t)
    if writer is not None:
        writer.release()
    return truth


def write_labels(truth: list[TruthFrame], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["Frame", "Emotion", "Group"])
        for t in truth:
            w.writerow([t.number, str(t.valence), t.group])


# --- walkthroughs: the robot sweeping across 2-3 groups, with occlusions and expression changes ---


def identity(file: str) -> str:
    """Who a faces-dev photo shows (``George_W_Bush_0503.jpg`` -> ``George_W_Bush``), as the splits use."""
    return re.sub(r"([_-]\d+)+$", "", Path(file).stem) or Path(file).stem


@dataclass(frozen=True)
class FaceTruth:
    """One visible (or hidden) face of a walkthrough frame."""

    person: str  # unique within the video: "g1p2" = group 1, slot 2
    identity: str  # who the photo shows
    label: str  # model label of the photo shown now
    x: float
    y: float
    w: float
    h: float
    visible: bool  # False while hidden (occluded or out of the picture)

    @property
    def valence(self) -> Valence:
        return VALENCE_OF[self.label]


@dataclass(frozen=True)
class WalkFrame:
    number: int
    time_s: float
    group: int  # 1-based: the true scene
    faces: tuple[FaceTruth, ...]

    @property
    def valence(self) -> Valence | None:
        """The frame's true group emotion: the predominant valence of the faces in sight."""
        return predominant([f.valence for f in self.faces if f.visible], polar_weight=1.5)


@dataclass(frozen=True)
class Change:
    """A person's expression switching mid-scene (to another photo, of the same person if any)."""

    person: str
    frame: int
    before: str
    after: str
    same_identity: bool


@dataclass(frozen=True)
class Walkthrough:
    path: Path
    fps: float
    frames: list[WalkFrame]
    changes: list[Change]
    #: the rate whose draws set the groups up (GroupSetup); None: a walkthrough made before that
    #: (at a rate other than 15 fps its groups 2-3 are set up unlike the same seed's at 15 fps)
    setup_fps: float | None = None

    def to_json(self) -> str:
        return json.dumps(
            {
                "video": self.path.name,
                "fps": self.fps,
                "setup_fps": self.setup_fps,
                "frames": [
                    {"number": f.number, "time_s": f.time_s, "group": f.group, "faces": [asdict(x) for x in f.faces]}
                    for f in self.frames
                ],
                "changes": [asdict(c) for c in self.changes],
            }
        )

    @classmethod
    def read(cls, video: Path) -> Walkthrough:
        """A walkthrough written earlier: the video and its truth beside it (VIDEO.json)."""
        doc = json.loads(video.with_suffix(".json").read_text())
        frames = [
            WalkFrame(f["number"], f["time_s"], f["group"], tuple(FaceTruth(**x) for x in f["faces"]))
            for f in doc["frames"]
        ]
        setup = doc.get("setup_fps")
        changes = [Change(**c) for c in doc["changes"]]
        return cls(video, float(doc["fps"]), frames, changes, None if setup is None else float(setup))

    @property
    def current(self) -> bool:
        """Made as make_walkthrough makes it now: at 15 fps always, at another rate only if its
        groups were set up at 15 fps (files made before that are remade)."""
        return self.fps == SETUP_FPS or self.setup_fps == SETUP_FPS


def _change_partner(person: Person, pool: list[Person], rng: np.random.Generator) -> tuple[Person, bool]:
    """Another photo of the same person with another valence if there is one, else of someone else."""
    own = [p for p in pool if identity(p.file) == identity(person.file) and p.valence is not person.valence]
    if own:
        return own[int(rng.integers(len(own)))], True
    other = [p for p in pool if p.valence is not person.valence]
    return other[int(rng.integers(len(other)))], False


#: the frame rate whose random draws set up each group (see GroupSetup)
SETUP_FPS = 15.0
#: how far apart the per-frame draws' seeds of two noise seeds lie (make_walkthrough)
NOISE_STRIDE = 7919


@dataclass(frozen=True)
class GroupSetup:
    """How one group is placed and what happens in it: drawn once, at :data:`SETUP_FPS`, so the
    same seed filmed at another rate shows the same scene (the same background, heights, tilts,
    hidden person, change and partner, at the same times); only the per-frame shake, noise and
    light are drawn anew at each rate. Times are in seconds from the group's start."""

    background: np.ndarray
    heights: tuple[float, ...]
    tilts: tuple[float, ...]
    hidden: int
    hide_from_s: float
    hide_to_s: float
    changer: int
    change_at_s: float
    partner: Person
    same_identity: bool
    sweep_px: float
    sweep_phase: float


def _draw_setup(
    group: Group, pool: list[Person], rng: np.random.Generator, width: int, height: int, n_frames: int, fps: float
) -> GroupSetup:
    """The group's setup, drawn from ``rng`` as the walkthroughs always drew it at ``fps``."""
    bg = scene_background(width, height, rng)
    n = len(group.people)
    heights = tuple(0.42 + 0.07 * float(rng.standard_normal()) for _ in range(n))
    tilts = tuple(float(rng.normal(0, 10.0)) for _ in range(n))
    hidden = int(rng.integers(n))
    hide_from = int(rng.integers(int(0.2 * n_frames), int(0.6 * n_frames)))
    hide_to = hide_from + int(rng.integers(int(0.3 * fps), int(0.8 * fps) + 1))
    changer = int(rng.integers(n))
    change_at = int(rng.integers(int(0.5 * n_frames), int(0.75 * n_frames)))
    partner, same = _change_partner(group.people[changer], pool, rng)
    sweep_px = float(rng.uniform(80, 160))
    sweep_phase = float(rng.uniform(0, 2 * np.pi))
    return GroupSetup(
        bg, heights, tilts, hidden, hide_from / fps, hide_to / fps, changer, change_at / fps, partner, same,
        sweep_px, sweep_phase,
    )  # fmt: skip


def walkthrough_frames(
    groups: list[Group],
    pool: list[Person],
    *,
    seconds_per_group: float = 6.0,
    fps: float = 15.0,
    size: tuple[int, int] = (640, 480),
    face_px: tuple[float, float] = (22.0, 140.0),
    seed: int = 0,
    noise: float = 6.0,
    light: float = 1.0,
    change: bool = True,
    sweep: float = 1.0,
    setups: list[GroupSetup] | None = None,
    drawn: list[GroupSetup] | None = None,
) -> Iterator[tuple[np.ndarray, WalkFrame, list[Change]]]:
    """Frames of a robot walking up to each group in turn, sweeping its camera across it.

    Per group: faces grow from ``face_px[0]`` to ``face_px[1]`` px while the camera pans across
    the group and back; one person is hidden for 0.3-0.8 s (someone passes in front); one person
    changes expression once, in the second half of the approach. Yields (image, truth, changes
    starting on that frame). ``setups``: the groups' setups to film (else drawn from the seed's
    stream, between the frames, and appended to ``drawn`` if given).
    """
    rng = np.random.default_rng(seed)
    width, height = size
    n_frames = int(round(seconds_per_group * fps))
    number = 0
    for gi, group in enumerate(groups, start=1):
        if setups is None:
            setup = _draw_setup(group, pool, rng, width, height, n_frames, fps)
            if drawn is not None:
                drawn.append(setup)
        else:
            setup = setups[gi - 1]
        n = len(group.people)
        shown = list(group.people)
        hide_from, hide_to = int(round(setup.hide_from_s * fps)), int(round(setup.hide_to_s * fps))
        change_at = int(round(setup.change_at_s * fps))
        sweep_px = setup.sweep_px * sweep
        for i in range(n_frames):
            number += 1
            t = i / max(1, n_frames - 1)
            side = face_px[0] * (face_px[1] / face_px[0]) ** t  # the robot walks at a steady pace
            changes = []
            if change and i == change_at:
                before = shown[setup.changer]
                shown[setup.changer] = setup.partner
                changes.append(
                    Change(f"g{gi}p{setup.changer + 1}", number, before.label, setup.partner.label, setup.same_identity)
                )
            frame = setup.background.copy()
            pan = sweep_px * np.sin(2 * np.pi * i / (n_frames / 1.5) + setup.sweep_phase)  # the camera's sweep
            shake = rng.normal(0, 1.5, 2)
            truth = []
            for k, (person, sy, tilt) in enumerate(zip(shown, setup.heights, setup.tilts, strict=True)):
                cx = width / 2 + (k - (n - 1) / 2) * side * 1.5 + pan + shake[0]
                cy = height * sy + shake[1]
                box = (float(cx - side * 0.4), float(cy - side / 2), float(side * 0.8), float(side))
                inside = box[0] >= 0 and box[0] + box[2] <= width and box[1] >= 0 and box[1] + box[3] <= height
                occluded = k == setup.hidden and hide_from <= i < hide_to
                if not occluded:
                    s = max(2, int(round(side)))
                    face = cv2.resize(person.image, (s, s), interpolation=cv2.INTER_AREA)
                    paste_face(frame, face, int(cx), int(cy), tilt + float(rng.normal(0, 1.5)))
                truth.append(
                    FaceTruth(
                        f"g{gi}p{k + 1}", identity(person.file), person.label, *box, bool(inside and not occluded)
                    )
                )
            if hide_from <= i < hide_to:  # the passer-by who hides the person
                x = int(width / 2 + (setup.hidden - (n - 1) / 2) * side * 1.5 + pan)
                cv2.rectangle(frame, (x - int(side), 0), (x + int(side), height), (60, 60, 70), -1)
            yield (
                degrade_frame(frame, rng, noise, light),
                WalkFrame(number, (number - 1) / fps, gi, tuple(truth)),
                changes,
            )


def make_walkthrough(
    people: list[Person],
    path: Path,
    *,
    groups: int = 3,
    seed: int = 0,
    seconds_per_group: float = 6.0,
    fps: float = 15.0,
    chosen: list[Group] | None = None,
    noise_seed: int = 0,
    moods: str = "turns",
    **looks: float | bool,
) -> Walkthrough:
    """Write one walkthrough video (MPEG-4) and return its ground truth (also written beside it as
    JSON). ``chosen``: these groups rather than random ones; ``looks``: noise, light, change. At a
    rate other than :data:`SETUP_FPS` the groups are set up as the same seed sets them at that rate
    (the frames at that rate are drawn first, and dropped), so that only the rate differs.
    ``noise_seed`` other than 0: the same scenes, with the per-frame shake, noise and light drawn
    from another seed (how much those draws alone move a benchmark's figure). ``moods``: how the
    groups' moods are chosen (:data:`MOODS`)."""
    rng = np.random.default_rng(seed)
    chosen = chosen or make_groups(people, groups, rng, moods)
    frames: list[WalkFrame] = []
    changes: list[Change] = []
    setups: list[GroupSetup] | None = None
    if fps != SETUP_FPS or noise_seed:
        setups = []
        for _ in walkthrough_frames(
            chosen, people, seconds_per_group=seconds_per_group, fps=SETUP_FPS, seed=seed + 1, drawn=setups,
            **looks,  # type: ignore[arg-type]
        ):  # fmt: skip
            pass

    def images() -> Iterator[tuple[np.ndarray, TruthFrame]]:
        for image, truth, started in walkthrough_frames(
            chosen,
            people,
            seconds_per_group=seconds_per_group,
            fps=fps,
            seed=seed + 1 + NOISE_STRIDE * noise_seed,
            setups=setups,
            **looks,  # type: ignore[arg-type]
        ):
            frames.append(truth)
            changes.extend(started)
            yield image, TruthFrame(truth.number, truth.group, truth.valence or Valence.NEUTRAL)

    write_video(images(), path, fps)
    walk = Walkthrough(path, fps, frames, changes, SETUP_FPS)
    path.with_suffix(".json").write_text(walk.to_json())
    return walk
