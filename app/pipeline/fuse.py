"""Fusion of the faces of one frame into the group's emotion, and of frames into a scene's."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from app.pipeline.config import Fusion
from app.pipeline.types import VALENCES, Face, FaceBox, FrameResult, Valence, valence_mass

if TYPE_CHECKING:
    from app.pipeline.config import PipelineConfig

ValenceMass = tuple[float, float, float]


def predominant(
    valences: Sequence[Valence],
    *,
    polar_weight: float,
    tiebreak: Sequence[ValenceMass] | None = None,
    weights: Sequence[float] | None = None,
) -> Valence | None:
    """The predominant valence, where positive and negative count ``polar_weight`` times a neutral
    (and each item ``weights[i]`` times, 1 by default).

    Ties are broken by the summed valence mass in ``tiebreak`` (one entry per item), then in the
    order positive, negative, neutral: a polar reading is the more informative one.
    """
    if not valences:
        return None
    weight = {Valence.POSITIVE: polar_weight, Valence.NEUTRAL: 1.0, Valence.NEGATIVE: polar_weight}
    score = dict.fromkeys(VALENCES, 0.0)
    for i, v in enumerate(valences):
        score[v] += weight[v] * (1.0 if weights is None else weights[i])
    best = max(score.values())
    tied = [v for v in (Valence.POSITIVE, Valence.NEGATIVE, Valence.NEUTRAL) if score[v] == best]
    if len(tied) == 1 or not tiebreak:
        return tied[0]
    mass = np.sum(np.asarray(tiebreak, dtype=np.float64), axis=0)
    return max(tied, key=lambda v: mass[VALENCES.index(v)])


def face_weights(faces: Sequence[Face]) -> np.ndarray:
    """Each face's weight in fusion: its reliability (a floor keeps a frame of unreliable faces
    decidable); 1 for every face when the method computes none."""
    if any(f.reliability is None for f in faces):
        return np.ones(len(faces))
    return np.asarray([max(float(f.reliability or 0.0), 1e-3) for f in faces], dtype=np.float64)


def fuse_faces(faces: Sequence[Face], *, fusion: Fusion, polar_weight: float) -> tuple[Valence | None, ValenceMass]:
    """The frame's valence and its fused (positive, neutral, negative) mass. No face: (None, zeros).

    Faces are weighted by their reliability where they have one (see :func:`face_weights`).
    """
    if not faces:
        return None, (0.0, 0.0, 0.0)
    masses = np.asarray([f.valence_probs for f in faces], dtype=np.float64)
    weights = face_weights(faces)
    if fusion is Fusion.PREDOMINANT:
        mean = (masses * weights[:, None]).sum(axis=0) / weights.sum()
        emotion = predominant(
            [f.valence for f in faces],
            polar_weight=polar_weight,
            tiebreak=(masses * weights[:, None]).tolist(),
            weights=weights.tolist(),
        )
        return emotion, _as_mass(mean)
    if fusion is Fusion.AREA:
        areas = np.asarray([max(f.box.area, 1e-9) for f in faces], dtype=np.float64) * weights
        fused = (masses * areas[:, None]).sum(axis=0) / areas.sum()
    else:  # Fusion.MEAN: average the 7-label vectors first, then read their valence
        probs = np.asarray([f.probs for f in faces], dtype=np.float64)
        fused = np.asarray(valence_mass((probs * weights[:, None]).sum(axis=0) / weights.sum()))
    return VALENCES[int(np.argmax(fused))], _as_mass(fused)


def frame_weight(faces: Sequence[Face], emotion: Valence | None) -> float | None:
    """The weight of a frame under ``scene_rule="weighted"``: the mean over its faces of reliability
    times the mass the face gives the frame's emotion (0-1; the frame confidence before issue 25's
    calibration, kept so that rule gives the answers it gave). None without faces or reliabilities."""
    if emotion is None or not faces or any(f.reliability is None for f in faces):
        return None
    k = VALENCES.index(emotion)
    return float(sum(float(f.reliability or 0.0) * f.valence_probs[k] for f in faces) / len(faces))


def frame_confidence(
    faces: Sequence[Face], emotion: Valence | None, mass: ValenceMass, calibration: tuple[float, float]
) -> float | None:
    """How likely the frame's emotion is right, 0-1: the fused mass of that emotion (``mass``, the
    reliability-weighted mean of the faces' valence masses) through the logistic ``calibration``
    (a, b): ``1 / (1 + exp(-(a * mass + b)))``, fitted on held-out walkthroughs
    (benchmarks/calibration.py); (0, 0): the mass itself. None without faces, and where the method
    computes no reliabilities (the paper's: nothing was fitted for it)."""
    if emotion is None or not faces or any(f.reliability is None for f in faces):
        return None
    m = mass[VALENCES.index(emotion)]
    a, b = calibration
    if a == 0 and b == 0:
        return m
    return 1.0 / (1.0 + math.exp(-(a * m + b)))


def _as_mass(v: np.ndarray) -> ValenceMass:
    return (float(v[0]), float(v[1]), float(v[2]))


class Stamped(Protocol):
    """What a frame's result keeps of the frame: its number, time and file."""

    @property
    def number(self) -> int: ...
    @property
    def time_s(self) -> float | None: ...
    @property
    def file(self) -> str | None: ...


def make_face(box: FaceBox, probs: Sequence[float] | np.ndarray, track: int | None, reliability: float | None) -> Face:
    values = probs.tolist() if isinstance(probs, np.ndarray) else [float(v) for v in probs]  # Python floats: round fast
    return Face(box, tuple(round(v, 5) for v in values), track, None if reliability is None else round(reliability, 4))


def fused_result(
    frame: Stamped, faces: list[Face], area: float, config: PipelineConfig, *, read_only: bool = False
) -> FrameResult:
    """The frame's emotion and confidence from its faces. ``area``: the biggest detected face,
    judged or not (faces too small to judge still tell how near the group is: Algorithm 1 sees
    every detection). ``read_only``: fuse only the faces actually read (raw frames)."""
    voters = [f for f in faces if f.reliability != 0.0] if read_only else faces
    emotion, mass = fuse_faces(voters, fusion=config.fusion, polar_weight=config.polar_weight)
    confidence = frame_confidence(voters, emotion, mass, config.frame_calibration)
    return FrameResult(frame.number, frame.time_s, frame.file, tuple(faces), emotion, mass, area, confidence)
