"""The groupmood command on real short videos (tests/data), and on bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from app.pipeline.types import EMOTIONS
from tests.conftest import VIDEOS


def check_contract(doc: dict, frames: int) -> None:  # type: ignore[type-arg]
    assert doc["schema"] == "groupmood.analysis/2"
    assert set(doc) == {"schema", "source", "settings", "frames", "scenes", "video", "people"}
    assert set(doc["settings"]) == {
        "beta",
        "detector",
        "model",
        "fusion",
        "method",
        "smooth_tau_s",
        "smooth_change_penalty",
        "scene_rule",
    }
    assert [f["number"] for f in doc["frames"]] == list(range(1, frames + 1))
    scenes = doc["scenes"]
    assert scenes[0]["start_frame"] == 1 and scenes[-1]["end_frame"] == frames
    for a, b in zip(scenes, scenes[1:], strict=False):
        assert a["end_frame"] + 1 == b["start_frame"]
    for s in scenes:
        assert s["start_frame"] <= s["key_frame"] <= s["end_frame"]
        shares = s["shares"]
        assert shares["frames"] == s["end_frame"] - s["start_frame"] + 1
        assert sum(shares["counts"].values()) == shares["with_face"] <= shares["frames"]
    video = doc["video"]["shares"]
    assert video["frames"] == frames
    assert video["counts"] == {
        v: sum(s["shares"]["counts"][v] for s in scenes) for v in ("positive", "neutral", "negative")
    }
    with_emotion = [f["emotion"] for f in doc["frames"] if f["emotion"]]
    assert video["with_face"] == len(with_emotion)
    assert video["faces"] == sum(len(f["faces"]) for f in doc["frames"])
    for f in doc["frames"]:
        assert set(f) == {"number", "time_s", "file", "emotion", "scene", "confidence", "faces"}
        scene = scenes[f["scene"] - 1]
        assert scene["start_frame"] <= f["number"] <= scene["end_frame"]
        assert (f["emotion"] is None) == (not f["faces"])
        for face in f["faces"]:
            assert set(face["probs"]) == set(EMOTIONS)
            assert abs(sum(face["probs"].values()) - 1) < 1e-3
            assert face["label"] == max(face["probs"], key=face["probs"].get)


def test_analyze_one_face_video_writes_every_output(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "a.json"
    code = main(
        [
            "analyze",
            str(VIDEOS / "single_face.mp4"),
            "--json",
            str(out),
            "--csv",
            str(tmp_path / "a.csv"),
            "--keyframes",
            str(tmp_path / "kf"),
            "--annotate",
            str(tmp_path / "a.mp4"),
            "--faces-csv",
            str(tmp_path),
            "--site",
            "Hall 2",
            "--quiet",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "video emotion:" in printed and "72 frames" in printed
    assert "shares (each frame with a face once)" in printed and "% positive, " in printed
    doc = json.loads(out.read_text())
    check_contract(doc, 72)
    assert doc["settings"]["method"] == "default" and doc["settings"]["detector"] == "yunet"
    assert doc["settings"]["smooth_tau_s"] == 2.0 and doc["settings"]["smooth_change_penalty"] == 4.0
    assert "smoothing 2 s" in printed
    with_face = [f for f in doc["frames"] if f["faces"]]
    assert len(with_face) >= 60  # one clearly visible face through the clip
    assert all(face["track"] == with_face[0]["faces"][0]["track"] for f in with_face for face in f["faces"][:1])
    with (tmp_path / "a.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 72 and rows[0]["number"] == "1"
    assert int(rows[10]["faces"]) == len(doc["frames"][10]["faces"])
    keyframes = sorted((tmp_path / "kf").glob("scene_*.jpg"))
    assert len(keyframes) == len(doc["scenes"])
    assert cv2.imread(str(keyframes[0])).shape == (360, 640, 3)
    video = cv2.VideoCapture(str(tmp_path / "a.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 72
    (faces_csv,) = tmp_path.glob("faces_*.csv")
    assert faces_csv.name == f"faces_Hall-2_single-face.mp4_default_{doc['settings']['model']}.csv"
    with faces_csv.open(newline="") as f:
        faces = list(csv.DictReader(f))
    assert len(faces) == sum(len(fr["faces"]) for fr in doc["frames"])
    assert {r["person"] for r in faces if r["person"]} == {str(p["track"]) for p in doc["people"]}


def test_face_then_no_face(tmp_path: Path) -> None:
    out = tmp_path / "b.json"
    args = ["analyze", str(VIDEOS / "face_noface.mov"), "--json", str(out), "--scene-rule", "weighted", "--quiet"]
    assert main(args) == 0
    doc = json.loads(out.read_text())
    check_contract(doc, doc["source"]["frames"])
    assert doc["settings"]["scene_rule"] == "weighted"  # the rule before, still there when chosen
    emotions = [f["emotion"] for f in doc["frames"]]
    assert emotions[0] is not None and emotions[-1] is None  # a face first, none at the end


def test_the_smoothing_chosen_is_in_the_settings_block(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s.json"
    args = ["analyze", str(VIDEOS / "single_face.mp4"), "--json", str(out), "--quiet"]
    assert main([*args, "--smooth", "0.5", "--change-penalty", "3"]) == 0
    assert "smoothing 0.5 s" in capsys.readouterr().out
    settings = json.loads(out.read_text())["settings"]
    assert settings["smooth_tau_s"] == 0.5 and settings["smooth_change_penalty"] == 3.0
    assert main([*args, "--smooth", "0"]) == 0
    assert "no smoothing" in capsys.readouterr().out
    settings = json.loads(out.read_text())["settings"]
    assert settings["smooth_tau_s"] == 0.0 and settings["smooth_change_penalty"] == 0.0


def test_a_folder_of_photos_is_summed_up_photo_by_photo(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    folder = tmp_path / "visit"
    folder.mkdir()
    (folder / "group.jpg").write_bytes((VIDEOS / "multi_face.jpg").read_bytes())
    cv2.imwrite(str(folder / "wall.png"), np.full((120, 160, 3), 90, np.uint8))  # no one in it
    assert main(["analyze", str(folder), "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("visit: 2 photos") and "read as it is and mirrored" in lines[2]
    group = next(line for line in lines if line.startswith("group.jpg"))
    assert group.split()[1] == "5" and "happy" in group  # five faces, smiling
    assert next(line for line in lines if line.startswith("wall.png")).split()[1:4] == ["0", "no", "face"]
    assert "2 photos: 1 positive, 0 neutral, 0 negative, 1 without a face" in lines
    assert not any(line.lstrip().startswith("scene") for line in lines)  # unrelated photos have no scenes


def test_no_face_video_has_no_emotion(tmp_path: Path) -> None:
    out = tmp_path / "c.json"
    assert main(["analyze", str(VIDEOS / "no_face.mp4"), "--json", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert doc["video"]["emotion"] is None and len(doc["scenes"]) == 1


def test_paper_method_uses_haar_and_no_tracks(tmp_path: Path) -> None:
    out = tmp_path / "d.json"
    assert main(["analyze", str(VIDEOS / "multi_face.jpg"), "--method", "paper", "--json", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    check_contract(doc, 1)
    assert doc["settings"]["detector"] == "haar"
    assert doc["settings"]["smooth_tau_s"] == 0.0  # no tracks, so nothing smoothed
    assert len(doc["frames"][0]["faces"]) >= 2  # a group photo
    assert all(face["track"] is None for face in doc["frames"][0]["faces"])


def test_group_photo_default_method_finds_the_group(tmp_path: Path) -> None:
    out = tmp_path / "e.json"
    assert main(["analyze", str(VIDEOS / "multi_face.jpg"), "--json", str(out), "--quiet"]) == 0
    assert len(json.loads(out.read_text())["frames"][0]["faces"]) >= 3


def test_min_face_and_min_score_filter_the_detections(tmp_path: Path) -> None:
    def faces(*extra: str) -> list[dict[str, float]]:
        out = tmp_path / "f.json"
        assert main(["analyze", str(VIDEOS / "multi_face.jpg"), "--json", str(out), "--quiet", *extra]) == 0
        found: list[dict[str, float]] = json.loads(out.read_text())["frames"][0]["faces"]
        return found

    every = faces("--min-score", "0.5")
    big = faces("--min-face", "100")
    assert 0 < len(big) < len(every)
    assert all(min(f["w"], f["h"]) >= 100 for f in big)
    assert faces("--min-score", "0.99") == []


@pytest.mark.parametrize(
    ("name", "content", "reason"),
    [
        ("missing.mp4", None, "no such file"),
        ("empty.mp4", b"", "empty"),
        ("text.mp4", b"just some text\n" * 100, "decode"),
    ],
)
def test_bad_input_is_one_line_exit_2_no_traceback(
    tmp_path: Path, name: str, content: bytes | None, reason: str
) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "analyze", str(path)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and reason in lines[0]
    assert "Traceback" not in proc.stderr


def test_invalid_beta_is_a_usage_error(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["analyze", str(VIDEOS / "multi_face.jpg"), "--beta", "0", "--quiet"]) == 2
    assert "beta" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--detect-fps", "-1"),
        ("--min-score", "2"),
        ("--min-face", "-3"),
        ("--far-search", "0.5"),
        ("--smooth", "-2"),
        ("--smooth", "nan"),  # argparse takes it as a float; it must not switch smoothing off silently
        ("--change-penalty", "-1"),
        ("--change-penalty", "nan"),
    ],
)
def test_an_out_of_range_option_is_named_in_its_error(capsys, option: str, value: str) -> None:  # type: ignore[no-untyped-def]
    assert main(["analyze", str(VIDEOS / "multi_face.jpg"), option, value, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert option in err and value in err and "Traceback" not in err, err


def test_evaluate_with_csv_labels(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    labels = tmp_path / "labels.csv"
    rows = ["Frame,Emotion"] + [f"{n},{'positive' if n <= 36 else ''}" for n in range(1, 73)] + ["200,negative"]
    labels.write_text("\n".join(rows) + "\n")
    assert main(["evaluate", str(VIDEOS / "single_face.mp4"), str(labels), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "37 labelled frames" in out  # 36 labelled + frame 200 (beyond the video: counts as wrong)
    assert "per-frame accuracy" in out and "confusion" in out


def test_evaluate_rejects_unknown_emotion(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    labels = tmp_path / "labels.csv"
    labels.write_text("Frame,Emotion\n1,joyful\n")
    assert main(["evaluate", str(VIDEOS / "single_face.mp4"), str(labels), "--quiet"]) == 2
    assert "joyful" in capsys.readouterr().err
