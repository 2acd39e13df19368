"""The face descriptor network (app/pipeline/identity.py) against face-api.js's own descriptors."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.pipeline.assets import FACE_RECOGNITION_WEIGHTS
from app.pipeline.identity import DESCRIPTOR_SIZE, FaceDescriber, distance, load_quantised, shards

DATA = Path(__file__).resolve().parents[1] / "data"
REFERENCE = json.loads((DATA / "face_recognition_reference.json").read_text())
#: the int8 weights' largest descriptor difference from face-api's recorded descriptors was 0.0079
#: (distances: 0.0073), and from the float32 port on those crops and their mirror images 0.0079
#: (distances: 0.0105; scripts/convert_face_recognition.py prints them); the float32 port is within
#: 4e-7 of face-api. The tolerances leave about twice the largest difference seen
DESCRIPTOR_ATOL = 0.02
DISTANCE_ATOL = 0.025


@pytest.fixture(scope="module")
def describer() -> FaceDescriber:
    return FaceDescriber()


def _crops() -> list[np.ndarray]:
    out = []
    for c in REFERENCE["crops"]:
        bgr = cv2.imread(str(DATA / "faces/images" / c["photo"]), cv2.IMREAD_COLOR)
        y0, y1, x0, x1 = c["box"]
        out.append(np.ascontiguousarray(bgr[y0:y1, x0:x1]))
    return out


def _person(photo: str) -> str:
    return photo.rsplit("_", 1)[0]


def test_the_shipped_weights_load_from_the_package_and_each_file_is_small() -> None:
    files = shards(FACE_RECOGNITION_WEIGHTS)
    assert [f.name for f in files] == [f"face_recognition_int8.{i}.npz" for i in range(1, len(files) + 1)]
    assert len(files) >= 2 and all(f.stat().st_size < 2_000_000 for f in files)
    assert (FACE_RECOGNITION_WEIGHTS.parent / "LICENSE.face-recognition").is_file()


def test_descriptors_match_face_apis_recorded_ones(describer: FaceDescriber) -> None:
    """8 non-square crops (face-api pads and resizes them itself), described in one batch."""
    recorded = np.array([c["descriptor"] for c in REFERENCE["crops"]])
    ours = describer.describe(_crops())
    assert ours.shape == (len(recorded), DESCRIPTOR_SIZE) and ours.dtype == np.float32
    np.testing.assert_allclose(ours, recorded, atol=DESCRIPTOR_ATOL)
    np.testing.assert_allclose(
        distance(ours[:, None], ours[None]), distance(recorded[:, None], recorded[None]), atol=DISTANCE_ATOL
    )
    one = describer.describe(_crops()[:1])  # a batch of one gives the same numbers
    np.testing.assert_allclose(one[0], ours[0], atol=1e-5)


def test_the_same_photo_mirrored_or_rescaled_stays_closer_than_other_people(describer: FaceDescriber) -> None:
    crops = _crops()
    people = [_person(c["photo"]) for c in REFERENCE["crops"]]
    base = crops[0]
    h, w = base.shape[:2]
    variants = [
        np.ascontiguousarray(base[:, ::-1]),
        cv2.resize(base, (w * 3 // 4, h * 3 // 4), interpolation=cv2.INTER_AREA),
        cv2.resize(base, (w * 5 // 4, h * 5 // 4), interpolation=cv2.INTER_LINEAR),
    ]
    d = describer.describe([base, *variants, *crops])
    others = [i for i, p in enumerate(people) if p != people[0]]
    to_variants = distance(d[1:4], d[0])
    to_others = distance(d[4:][others], d[0])
    assert to_variants.max() < to_others.min(), (to_variants, to_others)
    assert to_variants.max() < 0.3  # far below face-api's 0.6 "same person" threshold


def test_bad_input_gives_a_clear_error_or_a_defined_result(describer: FaceDescriber) -> None:
    with pytest.raises(ValueError, match="face crop 1 has shape"):
        describer.describe([_crops()[0], np.zeros((0, 5, 3), np.uint8)])
    assert describer.describe([]).shape == (0, DESCRIPTOR_SIZE)
    crop = _crops()[0]
    grey = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY)
    as_grey, as_bgr = describer.describe([grey, cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)])
    np.testing.assert_allclose(as_grey, as_bgr, atol=1e-6)  # a grey crop is read as grey BGR
    flat = describer.describe([np.full((40, 30, 3), 128, np.uint8)])
    assert np.isfinite(flat).all()


def test_distance_is_euclidean_and_broadcasts() -> None:
    a = np.zeros((3, DESCRIPTOR_SIZE))
    b = np.zeros((2, 1, DESCRIPTOR_SIZE))
    b[1, 0, 0] = 3.0
    b[1, 0, 1] = 4.0
    out = distance(a, b)
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out, [[0, 0, 0], [5, 5, 5]])


def test_missing_or_incomplete_weights_say_how_to_make_them(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="convert_face_recognition.py"):
        load_quantised(tmp_path / "face_recognition_int8")
    first = shards(FACE_RECOGNITION_WEIGHTS)[0]
    (tmp_path / "w.1.npz").write_bytes(first.read_bytes())  # one shard of three
    with pytest.raises(ValueError, match="lack .*convert_face_recognition.py"):
        load_quantised(tmp_path / "w")
