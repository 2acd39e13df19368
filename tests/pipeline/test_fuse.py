from __future__ import annotations

import math

import pytest

from app.pipeline.config import Fusion
from app.pipeline.fuse import face_weights, frame_confidence, frame_weight, fuse_faces, predominant
from app.pipeline.types import Face, FaceBox, Valence
from tests.fakes import one_hot

P, N, NEG = Valence.POSITIVE, Valence.NEUTRAL, Valence.NEGATIVE


def face(label: str, side: float = 10.0, confidence: float = 0.9) -> Face:
    return Face(FaceBox(0, 0, side, side, 1.0), one_hot(label, confidence))


@pytest.mark.parametrize(
    ("valences", "expected"),
    [
        ([], None),
        ([N], N),
        ([P], P),
        ([N, N, P], N),  # 2 > 1.5
        ([N, P], P),  # 1.5 > 1
        ([N, N, N, P, P], P),  # 3 < 3.0? equal -> tie broken in favour of the polar reading
        ([P, NEG], P),  # tie between the polar valences, no tie-break data: positive first
    ],
)
def test_predominant_weights_polar_valences(valences: list[Valence], expected: Valence | None) -> None:
    assert predominant(valences, polar_weight=1.5) == expected


def test_predominant_tie_broken_by_probability_mass() -> None:
    assert predominant([P, NEG], polar_weight=1.5, tiebreak=[(0.5, 0.1, 0.4), (0.1, 0.1, 0.8)]) == NEG


def test_no_face_no_emotion() -> None:
    for fusion in Fusion:
        assert fuse_faces([], fusion=fusion, polar_weight=1.5) == (None, (0.0, 0.0, 0.0))


def test_single_face_is_that_face_for_every_fusion() -> None:
    for fusion in Fusion:
        for label, valence in [("happy", P), ("surprise", N), ("angry", NEG), ("fear", NEG)]:
            assert fuse_faces([face(label)], fusion=fusion, polar_weight=1.5)[0] is valence


def test_area_fusion_lets_a_near_face_outweigh_two_far_ones() -> None:
    faces = [face("sad", 10), face("sad", 10), face("happy", 40)]
    assert fuse_faces(faces, fusion=Fusion.PREDOMINANT, polar_weight=1.5)[0] is NEG
    assert fuse_faces(faces, fusion=Fusion.AREA, polar_weight=1.5)[0] is P


def test_mean_fusion_uses_probability_mass_not_labels() -> None:
    # two faces barely neutral, one strongly happy: the labels say neutral, the mass says positive
    barely = Face(FaceBox(0, 0, 10, 10, 1), (0, 0, 0, 0.45, 0, 0, 0.55))
    strong = Face(FaceBox(0, 0, 10, 10, 1), (0, 0, 0, 1.0, 0, 0, 0))
    faces = [barely, barely, strong]
    assert fuse_faces(faces, fusion=Fusion.PREDOMINANT, polar_weight=1.0)[0] is N
    emotion, mass = fuse_faces(faces, fusion=Fusion.MEAN, polar_weight=1.0)
    assert emotion is P
    assert mass == pytest.approx(((0.45 * 2 + 1) / 3, 0.55 * 2 / 3, 0.0))


def reliable(label: str, reliability: float | None, side: float = 10.0) -> Face:
    return Face(FaceBox(0, 0, side, side, 1.0), one_hot(label, 0.9), reliability=reliability)


@pytest.mark.parametrize("fusion", list(Fusion))
def test_a_reliable_face_outweighs_two_unreliable_ones(fusion: Fusion) -> None:
    faces = [reliable("sad", 0.2), reliable("sad", 0.2), reliable("happy", 0.95)]
    emotion, _ = fuse_faces(faces, fusion=fusion, polar_weight=1.5)
    assert emotion is P
    equal = [reliable("sad", 0.5), reliable("sad", 0.5), reliable("happy", 0.5)]
    assert fuse_faces(equal, fusion=fusion, polar_weight=1.5)[0] is NEG


def test_without_reliabilities_every_face_counts_the_same() -> None:
    faces = [reliable("sad", None), reliable("sad", None), reliable("happy", None)]
    assert face_weights(faces).tolist() == [1.0, 1.0, 1.0]
    assert fuse_faces(faces, fusion=Fusion.PREDOMINANT, polar_weight=1.5)[0] is NEG
    assert frame_confidence(faces, NEG, (0.2, 0.3, 0.5), (4.0, -1.0)) is None  # nothing fitted for it
    assert frame_weight(faces, NEG) is None


def test_frame_weight_is_bounded_and_grows_with_reliability() -> None:
    low = frame_weight([reliable("happy", 0.3), reliable("happy", 0.4)], P)
    high = frame_weight([reliable("happy", 0.9), reliable("happy", 0.8)], P)
    assert low is not None and high is not None and 0.0 < low < high <= 1.0
    assert frame_weight([], None) is None


def test_frame_confidence_is_the_fused_mass_of_its_emotion_through_its_calibration() -> None:
    faces = [reliable("happy", 0.6), reliable("sad", 0.4)]
    emotion, mass = fuse_faces(faces, fusion=Fusion.PREDOMINANT, polar_weight=1.5)
    assert emotion is P
    assert frame_confidence(faces, emotion, mass, (0.0, 0.0)) == pytest.approx(mass[0])
    calibrated = frame_confidence(faces, emotion, mass, (4.0, -1.5))
    assert calibrated == pytest.approx(1 / (1 + math.exp(-(4.0 * mass[0] - 1.5))))
    # monotone: a frame whose faces agree more is more confident, and it stays a probability
    agreed = [reliable("happy", 0.6), reliable("happy", 0.4)]
    e2, m2 = fuse_faces(agreed, fusion=Fusion.PREDOMINANT, polar_weight=1.5)
    surer = frame_confidence(agreed, e2, m2, (4.0, -1.5))
    assert calibrated is not None and surer is not None and 0.0 < calibrated < surer < 1.0
    assert frame_confidence([], None, (0.0, 0.0, 0.0), (4.0, -1.5)) is None
