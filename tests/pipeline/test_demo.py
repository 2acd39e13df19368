"""The demo recording `serve --demo` loads shows what the product is for: three groups, read right."""

from __future__ import annotations

from app.pipeline.assets import ASSETS, DEMO_VIDEO
from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.run import analyze
from app.pipeline.sources import open_source
from app.pipeline.types import Valence


def test_the_demo_walkthrough_is_small_licensed_and_its_scenes_come_out_right() -> None:
    assert DEMO_VIDEO == ASSETS / "demo" / "walkthrough.mp4"
    assert DEMO_VIDEO.stat().st_size < 2_000_000
    licence = (ASSETS / "demo" / "LICENSE.walkthrough").read_text()
    assert "Apache License" in licence and "faces-dev" in licence
    config = PipelineConfig()
    analysis = analyze(open_source(DEMO_VIDEO), config, make_detector(config), make_classifier(config.model))
    assert [s.emotion for s in analysis.scenes] == [Valence.POSITIVE, Valence.NEGATIVE, Valence.NEUTRAL]
    assert [s.people for s in analysis.scenes] == [3, 3, 2]
