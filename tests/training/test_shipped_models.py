"""The shipped emotion weights load from the package and read the shipped face fixtures as benchmarked."""

from __future__ import annotations

import pytest

from app.pipeline.assets import FACEAPI_FT, FACEREC_FT, MINIXCEPTION_FT
from app.pipeline.models import DEFAULT_MODEL
from app.resources import assets_dir
from benchmarks.fertrain import FIXTURES, fixture_scores

#: (7-class, valence) on the 26 photos of tests/data/faces, as measured by
#: `python -m benchmarks.fertrain --fixtures faceapi-ft+minixception-ft+facerec-ft faceapi-ft+minixception-ft
#: faceapi-ft minixception-ft facerec-ft`
#: (docs/model-card.md). These photos are faces-dev photos the shipped weights trained on: a check
#: that the packaged files are the benchmarked ones, not a held-out score.
BENCHMARK = {
    DEFAULT_MODEL: (0.7308, 0.8077),  # faceapi-ft+minixception-ft+facerec-ft
    "faceapi-ft+minixception-ft": (0.6923, 0.7692),
    "faceapi-ft": (0.5769, 0.7308),
    "minixception-ft": (0.5000, 0.6154),
    "facerec-ft": (0.5000, 0.6923),
}


def test_the_weights_are_package_data_under_2_mb_each_with_their_notes_beside_them() -> None:
    models = assets_dir() / "models"
    for path in (FACEAPI_FT, MINIXCEPTION_FT, FACEREC_FT):
        assert path.parent == models and path.is_file()
        assert path.stat().st_size < 2_000_000
    assert (models / "MODEL_CARD.md").is_file()
    for name in ("faceapi-ft", "minixception-ft", "facerec-ft"):
        assert (models / f"LICENSE.{name}").is_file()


@pytest.mark.parametrize("model", sorted(BENCHMARK))
def test_the_shipped_weights_score_their_benchmark_on_the_fixture_faces(model: str) -> None:
    assert (FIXTURES / "labels.csv").is_file()
    seven, valence, n = fixture_scores(model)
    assert n == 26
    want_seven, want_valence = BENCHMARK[model]
    assert abs(seven - want_seven) <= 0.01 and abs(valence - want_valence) <= 0.01
