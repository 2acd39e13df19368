"""Fusion of the faces of one frame into the group's emotion, and of frames into a scene's."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.pipeline.config import Fusion
from app.pipeline.types import VALENCES, Face, Valence, valence_mass

ValenceMass = tuple[float, float, float]


def predominant(
    valences: Sequence[Valence],
    *,
    polar_weight: float,
    tiebreak: Sequence[ValenceMass] | None = None,
) -> Valence | None:
    """The predominant valence, where positive and negative count ``polar_weight`` times a neutral.

    Ties are broken by the summed valence mass in ``tiebreak`` (one entry per item), then in the
    order positive, negative, neutral: a polar reading is the more informative one.
    """
    if not valences:
        return None
    weight = {Valence.POSITIVE: polar_weight, Valence.NEUTRAL: 1.0, Valence.NEGATIVE: polar_weight}
    score = dict.fromkeys(VALENCES, 0.0)
    for v in valences:
        score[v] += weight[v]
    best = max(score.values())
    tied = [v for v in (Valence.POSITIVE, Valence.NEGATIVE, Valence.NEUTRAL) if score[v] == best]
    if len(tied) == 1 or not tiebreak:
        return tied[0]
    mass = np.sum(np.asarray(tiebreak, dtype=np.float64), axis=0)
    return max(tied, key=lambda v: mass[VALENCES.index(v)])


def fuse_faces(faces: Sequence[Face], *, fusion: Fusion, polar_weight: float) -> tuple[Valence | None, ValenceMass]:
    """The frame's valence and its fused (positive, neutral, negative) mass. No face: (None, zeros)."""
    if not faces:
        return None, (0.0, 0.0, 0.0)
    masses = np.asarray([f.valence_probs for f in faces], dtype=np.float64)
    if fusion is Fusion.PREDOMINANT:
        mean = masses.mean(axis=0)
        emotion = predominant([f.valence for f in faces], polar_weight=polar_weight, tiebreak=masses.tolist())
        return emotion, _as_mass(mean)
    if fusion is Fusion.AREA:
        areas = np.asarray([max(f.box.area, 1e-9) for f in faces], dtype=np.float64)
        fused = (masses * areas[:, None]).sum(axis=0) / areas.sum()
    else:  # Fusion.MEAN: average the 7-label vectors first, then read their valence
        probs = np.asarray([f.probs for f in faces], dtype=np.float64).mean(axis=0)
        fused = np.asarray(valence_mass(probs))
    return VALENCES[int(np.argmax(fused))], _as_mass(fused)


def _as_mass(v: np.ndarray) -> ValenceMass:
    return (float(v[0]), float(v[1]), float(v[2]))
