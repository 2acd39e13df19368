"""The steps of adapting the parent model to a site, shared by the worker's job
(:mod:`app.worker.adapt_job`) and ``groupmood adapt`` (which runs them in-process):

1. the site's face labels (from its recordings that are not excluded), each matched to the person
   of the analysed face its box overlaps (:mod:`app.db.adaptations`);
2. each labelled face cropped from its recording's stored video as the analyser crops it;
3. the parent model's reading of each crop (its log-probabilities);
4. :func:`app.training.adapt.adapt`: fitted and scored by person-wise cross-validation;
5. if it won, registered under the site's name (:func:`app.pipeline.model_store.register_adapter`).

No database writes here: the caller writes (the worker through its single writer).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from sqlalchemy.orm import Session

from app.db import adaptations as store
from app.db.adaptations import LabelledFace
from app.db.models import Site
from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.types import FaceBox, Image

#: (share of the whole job done, a line for its log)
Progress = Callable[[float, str], None]
#: crops read by the parent model at once
READ_BATCH = 32
#: the next labelled frame is reached by decoding on when it is at most this many frames ahead
#: (a seek costs about as much as decoding a dozen frames)
DECODE_AHEAD = 12
#: where each step ends, as a share of the whole job (the fit takes the rest, up to 0.97)
COLLECTED, CROPPED, READ, FITTED = 0.05, 0.3, 0.45, 0.97


class Stopped(Exception):
    """``stop()`` turned true between two steps."""


@dataclass
class SiteLabels:
    """The site's labelled faces that can be read, and why the others cannot."""

    faces: list[LabelledFace] = field(default_factory=list)
    #: recording id -> its stored video
    videos: dict[int, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def recordings(self) -> list[int]:
        return sorted({f.recording_id for f in self.faces})


def parent_model(name: str, registry: Path) -> str:
    """The model an adaptation starts from: a bundled or registered name (or several joined by +),
    none of them a site's adaptation itself. Raises ModelError naming the fix."""
    from app.pipeline import model_store
    from app.pipeline.models import ModelError, check_model_name

    check_model_name(name, registry)
    for member in name.split("+"):
        info = model_store.model_info(registry, member)
        if info.kind == "adapted":
            raise ModelError(f"{member} is itself a site's adaptation (of {info.parent}): adapt {info.parent} instead")
    return name


def site_labels(session: Session, site: Site) -> SiteLabels:
    """Step 1: the site's face labels with their people, from the recordings that keep a video."""
    out = SiteLabels()
    recordings = store.site_recordings(session, site_id=site.id)
    labelled = {lab.recording_id for lab in store.face_labels(session, recording_ids=[r.id for r in recordings])}
    for rec in recordings:
        if rec.id not in labelled:
            continue
        faces = store.recording_faces(session, recording_id=rec.id)
        found = store.labelled_faces(session, rec, faces)
        path = Path(rec.source_path) if rec.source_path else None
        if rec.kind != "upload" or path is None or not path.is_file():
            out.notes.append(
                f"recording {rec.id} ({rec.title}) keeps no video to crop its faces from: its {len(found)} "
                "face labels are left out"
            )
            continue
        out.faces.extend(found)
        out.videos[rec.id] = path
    return out


def read_frames(path: Path, numbers: Iterable[int]) -> Iterator[tuple[int, Image | None]]:
    """Frames ``numbers`` (1-based) of a video, in order, as the frame routes read them (a seek) or,
    when the next one is a few frames ahead, by decoding on; None for a frame that cannot be read."""
    cap = cv2.VideoCapture(str(path))
    try:
        position = 0  # the number of the next frame cap.read() returns (0: unknown)
        for number in sorted(set(numbers)):
            if not cap.isOpened():
                yield number, None
                continue
            if not position or not 0 <= number - position <= DECODE_AHEAD:
                cap.set(cv2.CAP_PROP_POS_FRAMES, number - 1)
                position = number
            image = None
            while position <= number:
                ok, image = cap.read()
                position += 1
                if not ok:
                    image, position = None, 0
                    break
            yield number, image
    finally:
        cap.release()


def crops(
    labels: SiteLabels, config: PipelineConfig, stop: Callable[[], bool], progress: Progress
) -> tuple[list[LabelledFace], list[Image]]:
    """Step 2: each labelled face cropped from its video (``config.frame_crop_margin``, as the
    analyser crops video frames); faces whose frame cannot be decoded are left out (and said)."""
    by_recording: dict[int, list[LabelledFace]] = {}
    for f in labels.faces:
        by_recording.setdefault(f.recording_id, []).append(f)
    kept: list[LabelledFace] = []
    images: list[Image] = []
    done = 0
    for rid, faces in by_recording.items():
        wanted: dict[int, list[LabelledFace]] = {}
        for f in faces:
            wanted.setdefault(f.frame, []).append(f)
        missing = 0
        for number, image in read_frames(labels.videos[rid], wanted):
            if stop():
                raise Stopped
            for f in wanted[number]:
                crop = None if image is None else crop_face(image, FaceBox(*f.box, 1.0), config.frame_crop_margin)
                if crop is None or not crop.size:
                    missing += 1
                    continue
                kept.append(f)
                images.append(crop)
            done += len(wanted[number])
            progress(COLLECTED + (CROPPED - COLLECTED) * done / max(1, len(labels.faces)), "")
        if missing:
            progress(
                COLLECTED + (CROPPED - COLLECTED) * done / max(1, len(labels.faces)),
                f"recording {rid}: {missing} labelled faces could not be cropped (frame not decodable, or the "
                "box outside it) and are left out",
            )
    return kept, images


def read_crops(
    classifier: Any, images: Sequence[Image], config: PipelineConfig, stop: Callable[[], bool], progress: Progress
) -> npt.NDArray[np.float32]:
    """Step 3: the parent's log-probabilities of each crop, read as the analyser reads video faces
    (mirrored too when ``config.flip_tta``)."""
    from app.pipeline.classify.adapter import log_probs

    out = np.zeros((len(images), 7), dtype=np.float64)
    for start in range(0, len(images), READ_BATCH):
        if stop():
            raise Stopped
        batch = list(images[start : start + READ_BATCH])
        probs = classifier.predict(batch).astype(np.float64)
        if config.flip_tta:
            mirrored = [np.ascontiguousarray(c[:, ::-1]) for c in batch]
            probs = (probs + classifier.predict(mirrored).astype(np.float64)) / 2
        out[start : start + len(batch)] = probs
        progress(CROPPED + (READ - CROPPED) * (start + len(batch)) / len(images), "")
    return log_probs(out)


@dataclass(frozen=True)
class Outcome:
    """What an adaptation ends with: its figures (the API's ``result``) and the model it registered."""

    result: dict[str, Any]
    model: str | None
    lines: list[str]


def run_steps(
    session: Session,
    site: Site,
    parent: str,
    *,
    classifier: Callable[[str], Any],
    registry: Path,
    progress: Progress,
    stop: Callable[[], bool],
    meta: dict[str, Any] | None = None,
) -> Outcome:
    """Steps 1-5. Raises AdaptError (too few labels: the message says what to label) and Stopped."""
    from app.pipeline import model_store
    from app.pipeline.classify.adapter import holds_adapter
    from app.pipeline.models import ModelError
    from app.training.adapt import AdaptStopped, SiteFace, adapt, load_anchors

    labels = site_labels(session, site)
    session.rollback()  # the reads are done: no transaction is held open during the long steps
    for note in labels.notes:
        progress(COLLECTED, note)
    people = len({(f.recording_id, f.person) for f in labels.faces if f.person is not None})
    unmatched = sum(f.person is None for f in labels.faces)
    progress(
        COLLECTED,
        f"{len(labels.faces)} labelled faces in {len(labels.recordings)} recordings of site {site.name!r}, "
        f"of {people} people (face tracks that last) and {unmatched} faces no track holds",
    )
    config = PipelineConfig()
    kept, images = crops(labels, config, stop, progress)
    parent_classifier = classifier(parent)
    if holds_adapter(parent_classifier):
        raise ModelError(f"the parent {parent} is itself a site's adaptation: adapt the model it was made from")
    logp = read_crops(parent_classifier, images, config, stop, progress) if images else np.zeros((0, 7), np.float32)
    progress(READ, f"read {len(images)} faces with {parent}")
    faces = [SiteFace(f.recording_id, f.person, f.frame, f.box, f.label, logp[i]) for i, f in enumerate(kept)]
    anchors = load_anchors(parent)
    progress(
        READ,
        f"anchors: {len(anchors.label)} of the base training photos"
        if anchors
        else f"{parent} has no anchors: the adapter is fitted on the site's faces alone",
    )

    def fit_progress(share: float, line: str) -> None:
        progress(READ + (FITTED - READ) * share, line)

    try:
        result = adapt(faces, anchors, progress=fit_progress, stop=stop)
    except AdaptStopped:
        raise Stopped from None
    figures = result.figures()
    lines = [result.reason]
    model: str | None = None
    if result.won:
        model = model_store.site_model_name(site.name)
        replaced = (registry / f"{model}.pt").is_file()
        info = {**(meta or {}), "recordings": labels.recordings}
        # FittedAdapter declares n_labels a settable attribute; AdaptResult (frozen) has it read-only
        model_store.register_adapter(registry, model, result, parent, site.name, info)  # type: ignore[arg-type]
        lines.append(f"registered as {model}" + (" (this new version replaces the earlier one)" if replaced else ""))
    figures["registered"] = model
    figures["parent_model"] = parent
    return Outcome(figures, model, lines)
