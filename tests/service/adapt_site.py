"""A site to adapt to, made of real faces: a video of faces-dev photos (each person shown for a few
frames), stored as an analysed recording of the site with one face track a person, and the staff
labels of two faces a person.

The labels are the parent model's own reading of each crop with one site-specific twist (what it
reads as neutral, this site's staff call sad): a consistent relabelling an adapter must learn. The
same labels shuffled among the faces are noise it must not win with.
"""

from __future__ import annotations

import csv
import random
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.db import repository as repo
from app.db.models import RecordingStatus
from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.types import EMOTIONS, VALENCE_OF, Face, FaceBox, FrameResult
from app.worker.adapt_steps import read_frames

#: the parent adapted in these tests: the paper's FER2013 network, which never saw faces-dev (the
#: fine-tuned models learnt these very photos, and their anchors hold them to their reading)
PARENT = "minixception"
#: the site's people by what the parent reads on their face: many look neutral to it (and this
#: site's staff call them sad), some happy, some sad
PEOPLE = {"neutral": 18, "happy": 10, "sad": 6}
#: faces-dev photos looked at to find them, in labels.csv order
CANDIDATES = {"neutral": 120, "happiness": 30, "sadness": 30}
SIZE = 256  # the frames are SIZE x SIZE
BOX = (24, 16, 208, 232)  # the face: the photos are face crops already
FRAMES_PER_PERSON = 3  # a track of 3 frames is a person (app/pipeline/scenes.py PEOPLE_MIN_FRAMES)
LABELLED = (1, 3)  # the person's frames that get a label
FPS = 10.0


def _frame(image: Path) -> np.ndarray:
    return cv2.resize(cv2.imread(str(image)), (SIZE, SIZE), interpolation=cv2.INTER_AREA)


def photos(faces_dev: Path, model: str = PARENT) -> list[Path]:
    """PEOPLE's photos: faces-dev photos chosen by what ``model`` reads on their face crop."""
    from app.pipeline.classify import make_classifier

    with (faces_dev / "labels.csv").open() as f:
        rows = list(csv.DictReader(f))
    looked = [
        faces_dev / "images" / r["image"]
        for lab, n in CANDIDATES.items()
        for r in [r for r in rows if r["emotion"] == lab][:n]
    ]
    margin = PipelineConfig().frame_crop_margin
    crops = [crop_face(_frame(p), FaceBox(*BOX, 1.0), margin) for p in looked]
    readings = [EMOTIONS[int(i)] for i in make_classifier(model).predict(crops).argmax(axis=1)]
    out: list[Path] = []
    for reading, n in PEOPLE.items():
        out += [p for p, r in zip(looked, readings, strict=True) if r == reading][:n]
    assert len(out) == sum(PEOPLE.values()), "faces-dev holds fewer photos of such readings than PEOPLE wants"
    return out


def make_video(path: Path, images: list[Path]) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (SIZE, SIZE))
    for image in images:
        frame = _frame(image)
        for _ in range(FRAMES_PER_PERSON):
            writer.write(frame)
    writer.release()
    return path


def parent_probs(video: Path, frames: int, model: str = PARENT) -> np.ndarray:
    """(frames, 7): the parent's reading of the face of each frame, read as the adaptation reads it."""
    from app.pipeline.classify import make_classifier

    margin = PipelineConfig().frame_crop_margin
    crops = [crop_face(image, FaceBox(*BOX, 1.0), margin) for _, image in read_frames(video, range(1, frames + 1))]
    return make_classifier(model).predict(crops).astype(np.float64)


def add_recording(client: TestClient, *, site: str, video: Path, probs: np.ndarray, title: str = "tour") -> int:
    """The video as an analysed upload of ``site``: a face a frame, one track a person."""
    people = len(probs) // FRAMES_PER_PERSON
    results = []
    for number in range(1, len(probs) + 1):
        person = (number - 1) // FRAMES_PER_PERSON
        face = Face(FaceBox(*BOX, 0.9), tuple(float(p) for p in probs[number - 1]), track=person, reliability=0.8)
        results.append(FrameResult(number, (number - 1) / FPS, None, (face,), face.valence))
    with client.app.state.sessions() as session:  # type: ignore[attr-defined]
        rec = repo.create_recording(
            session,
            title=title,
            kind="upload",
            status=RecordingStatus.DONE,
            site=site,
            original_name=video.name,
            source_path=str(video),
            settings={},
        )
        rec.frames, rec.fps, rec.width, rec.height = len(probs), FPS, SIZE, SIZE
        repo.upsert_frames(session, recording_id=rec.id, rows=results)
        session.commit()
        assert people == len(probs) / FRAMES_PER_PERSON
        return rec.id


def site_labels(probs: np.ndarray, *, twist: bool = True) -> list[str]:
    """One label a labelled face: the parent's reading, but what it reads as neutral is sad here
    (``twist``; without it, the parent's reading as it is)."""
    out = []
    for person in range(len(probs) // FRAMES_PER_PERSON):
        for k in LABELLED:
            reading = EMOTIONS[int(np.argmax(probs[person * FRAMES_PER_PERSON + k - 1]))]
            out.append("sad" if twist and reading == "neutral" else reading)
    return out


def shuffled(probs: np.ndarray, seed: int = 0) -> list[str]:
    """Labels that say nothing of their face: the parent's readings dealt out among the faces at
    random (the labels as a whole are those the parent sees, so no shift of them all can help
    either; the twisted labels shuffled would be mostly sad, and an adapter that learns only that
    the site says sad more often would rightly gain)."""
    out = site_labels(probs, twist=False)
    random.Random(seed).shuffle(out)
    return out


def label(client: TestClient, rid: int, labels: list[str]) -> None:
    """Staff labels, in site_labels()' order, through the REST API."""
    box = dict(zip("xywh", BOX, strict=True))
    i = 0
    for person in range(len(labels) // len(LABELLED)):
        for k in LABELLED:
            frame = person * FRAMES_PER_PERSON + k
            body = {"kind": "face", "frame_start": frame, "box": box, "label": labels[i], "author": "staff"}
            response = client.post(f"/api/v1/recordings/{rid}/labels", json=body)
            assert response.status_code == 201, response.text
            i += 1


def valences(labels: list[str]) -> set[str]:
    return {str(VALENCE_OF.get(lab, lab)) for lab in labels}


@dataclass(frozen=True)
class SiteVideo:
    video: Path
    probs: np.ndarray  # the parent's reading of each frame's face

    @property
    def labels(self) -> list[str]:
        return site_labels(self.probs)


@pytest.fixture(scope="session")
def hall(shared: Path, tmp_path_factory: pytest.TempPathFactory) -> SiteVideo:
    """The site's video and the parent's reading of it, made once for the session."""
    video = make_video(tmp_path_factory.mktemp("site") / "hall.mp4", photos(shared / "data" / "faces-dev"))
    frames = sum(PEOPLE.values()) * FRAMES_PER_PERSON
    return SiteVideo(video, parent_probs(video, frames))
