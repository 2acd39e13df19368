"""The JSON contract gains, backward-compatibly, reliability, confidence, people and the source kind."""

from __future__ import annotations

import json
from pathlib import Path

from app.pipeline.config import PipelineConfig
from app.pipeline.export import SCHEMA, analysis_document, write_json
from app.pipeline.run import analyze
from tests.fakes import BrightnessClassifier, ScriptedDetector
from tests.pipeline.test_run import HAPPY, SAD, UNGATED, ListSource, walk


def test_the_document_carries_the_new_fields_and_keeps_the_old_ones(tmp_path: Path) -> None:
    frames, boxes = walk([(HAPPY, SAD), (SAD,)], 20)
    analysis = analyze(ListSource(frames), PipelineConfig(**UNGATED), ScriptedDetector(boxes), BrightnessClassifier())
    write_json(analysis, tmp_path / "a.json")
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc == json.loads(json.dumps(analysis_document(analysis)))
    assert doc["schema"] == SCHEMA
    assert doc["source"]["kind"] == "video"
    assert {"path", "frames", "fps", "width", "height"} <= set(doc["source"])
    frame = doc["frames"][5]
    assert {"number", "time_s", "file", "emotion", "scene", "faces"} <= set(frame)
    assert 0.0 <= frame["confidence"] <= 1.0
    face = frame["faces"][0]
    assert {"x", "y", "w", "h", "score", "track", "label", "valence", "probs"} <= set(face)
    assert 0.0 < face["reliability"] < 1.0
    assert [s["people"] for s in doc["scenes"]] == [2, 1]
    assert {"number", "start_frame", "end_frame", "emotion", "key_frame"} <= set(doc["scenes"][0])
