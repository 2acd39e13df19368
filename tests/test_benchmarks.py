"""The benchmark scripts stay runnable: each runs on a tiny input and reports what it promises.

Their figures (speed, memory, accuracy) are measured by running them in full; here they are
only run small, and nothing is asserted about how fast or how accurate.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import FACES, FACES_DEV, ROOT


def run(*args: str) -> str:
    proc = subprocess.run(
        [sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=600, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


@pytest.mark.slow
def test_speed_benchmark_reports_stages_and_memory(tmp_path: Path, shared: Path) -> None:
    out = run(
        "benchmarks.speed", "--minutes", "0.05", "0.1", "--live", "2", "--faces", str(FACES_DEV), "--out", str(tmp_path)
    )
    assert (tmp_path / "speed_0.05min.mp4").is_file() and (tmp_path / "speed_0.1min.mp4").is_file()
    for line in ("0.05 min  decode", "0.05 min  detect", "0.05 min  full", "0.1 min  full"):
        assert line in out
    assert "per frame: decode" in out and "RSS while running" in out
    assert "live x2" in out and "peak RSS after each pass" in out
    assert "full / (decode + detect) =" in out and "peak RSS by length: 0.05 min" in out


@pytest.mark.slow
def test_accuracy_benchmark_writes_its_report(tmp_path: Path, shared: Path) -> None:
    small = ("--videos", "1", "--seconds-per-group", "1.5", "--photos", "12")
    out = run("benchmarks.accuracy", *small, "--faces", str(FACES_DEV), "--out", str(tmp_path))
    report = json.loads((tmp_path / "accuracy.json").read_text())
    for method in ("default", "paper"):
        walk = report["walkthroughs"][method]
        assert walk["scenes_right"].endswith("/3") and walk["videos_right"].endswith("/1")
        assert 0.0 <= walk["frame_valence_acc"] <= 1.0 and walk["frames_with_face"] > 0
        assert walk["face_valence_acc_by_height"] and walk["changes_shown"].endswith("/3")
    photos = report["photos"]
    assert photos["photos"] == 12 and photos["folder_kind"] == "photos"
    assert 0.0 <= photos["folder"]["acc7"] <= photos["folder"]["acc_valence"] <= 1.0
    assert (tmp_path / "walk_1_1.5s.json").is_file()
    assert "per-frame" in out


@pytest.mark.slow
def test_camera_benchmark_reads_photos_in_frames_with_each_effect(tmp_path: Path, shared: Path) -> None:
    out = run("benchmarks.camera", "--limit", "12", "--faces", str(FACES_DEV), "--out", str(tmp_path))
    report = json.loads((tmp_path / "camera.json").read_text())
    assert report["photos"] == 12
    runs = report["runs"]
    assert {"photo", "  + head tilt", "  + MPEG-4", "frame, photo side 80, all effects"} <= set(runs)
    for r in runs.values():
        assert 0 < r["found"] <= 12 and r["of"] == 12
        assert 0.0 <= r["margin 0"]["valence_acc"] <= 1.0 and 0.0 <= r["margin 0.2"]["valence_acc"] <= 1.0
    # faces shrink with the side they are set in at, and the MPEG-4 pass keeps every frame
    assert runs["frame, photo side 250"]["median_face_px"] > runs["frame, photo side 80"]["median_face_px"]
    assert runs["  + MPEG-4"]["found"] >= runs["frame, photo side 250"]["found"] - 2
    assert "bare box" in out


@pytest.mark.slow
def test_finetune_benchmark_trains_and_scores_both_models(tmp_path: Path, shared: Path) -> None:
    import shutil

    extra = tmp_path / "faces-extra"  # the first 300 of faces-extra: its path through, in a minute
    (extra / "images").mkdir(parents=True)
    rows = (FACES_DEV.parent / "faces-extra" / "labels.csv").read_text().splitlines()[:301]
    (extra / "labels.csv").write_text("\n".join(rows) + "\n")
    for row in rows[1:]:
        shutil.copy(FACES_DEV.parent / "faces-extra" / "images" / row.split(",")[0], extra / "images")
    args = ["--epochs", "1", "--faces", str(FACES_DEV), "--extra", str(extra), "--out", str(tmp_path / "ft.pt")]
    out = run("benchmarks.finetune", *args)
    report = json.loads((tmp_path / "finetune.json").read_text())
    assert set(report["results"]) == {"minixception", str(tmp_path / "ft.pt")}
    assert set(report["results"]["minixception"]) == {"faces-dev", "faces-extra", "both"}
    assert report["epochs"] == 1 and report["peak_rss_mb"] > 0
    assert "training: 1 epochs" in out


@pytest.mark.slow
def test_service_benchmark_streams_and_reads(shared: Path) -> None:
    out = run("benchmarks.service", "--seconds", "2", "--frames", "1500", "--repeat", "2")
    answered = re.search(r"(\d+)/(\d+) answered", out)
    assert answered and int(answered[2]) == 30 and int(answered[1]) > 0  # 2 s at 15 fps sent
    for name in ("frames window (1,000)", "all frames (1,500)", "export.csv", "export.json"):
        assert f"GET {name}" in out


def test_classifier_benchmark_reports_each_batch_size() -> None:  # the shipped faces are enough for it
    out = run("benchmarks.classifier", "--sizes", "1", "4", "--seconds", "0.2", "--faces", str(FACES))
    rows = [line.split() for line in out.splitlines() if line.strip()[:1].isdigit()]
    assert [r[0] for r in rows] == ["1", "4"] and all(float(r[1]) > 0 for r in rows)


def test_crossval_folds_keep_a_person_together_and_spread_the_biggest(tmp_path: Path) -> None:
    from app.training.data import Sample
    from benchmarks.crossval import Photo, assign_folds

    def photo(name: str) -> Photo:
        return Photo(Sample(tmp_path / f"{name}.jpg", "happy"), "faces-dev", crop=None)  # type: ignore[arg-type]

    photos = [photo(f"Big_{i}") for i in range(40)] + [photo(f"Tall_{i}") for i in range(30)]
    photos += [photo(f"Person{j}_0001") for j in range(50)]
    folds = assign_folds(photos, 5)
    by_person: dict[str, set[int]] = {}
    for p, f in zip(photos, folds, strict=True):
        by_person.setdefault(p.sample.group, set()).add(f)
    assert all(len(s) == 1 for s in by_person.values())  # nobody on both sides of a fold
    assert by_person["Big"] != by_person["Tall"]  # the two biggest people are in different folds
    sizes = sorted(folds.count(k) for k in range(5))
    assert sizes == [16, 17, 17, 30, 40]  # the 50 one-photo people fill the three folds left


@pytest.mark.slow
def test_crossval_benchmark_reads_every_photo_once(tmp_path: Path) -> None:
    faces = tmp_path / "faces-dev"  # the bundled test faces, without a faces-extra beside them
    import shutil

    shutil.copytree(FACES, faces)
    out = run(
        "benchmarks.crossval",
        "--backbone",
        "minixception",
        "--head-only",
        "--folds",
        "2",
        "--epochs",
        "1",
        "--faces",
        str(faces),
        "--out",
        str(tmp_path / "cv.json"),
    )
    report = json.loads((tmp_path / "cv.json").read_text())
    assert [r["fold"] for r in report["folds"]] == [0, 1]
    assert all(Path(r["model"]).is_file() for r in report["folds"])
    assert report["fine_tuned"]["faces-dev"]["photos"] == report["zero_shot"]["faces-dev"]["photos"] == 26
    assert set(report["fold_of_person"].values()) == {0, 1}
    assert "fine-tuned 7-class / valence" in out


@pytest.mark.slow
def test_heldout_benchmark_scores_each_part(tmp_path: Path) -> None:
    import shutil

    shutil.copytree(FACES, tmp_path / "faces-dev")  # no faces-extra beside it
    out = run("benchmarks.heldout", "minixception", "--faces", str(tmp_path / "faces-dev"))
    header, row = out.strip().splitlines()[-2:]
    assert "faces-dev" in header and "film-stills" in header and "faces-extra" not in header
    assert row.startswith("minixception") and row.count("%") == 8


def test_the_benchmarks_read_held_out_people_with_the_held_out_twins(monkeypatch: pytest.MonkeyPatch) -> None:
    """The shipped fine-tuned weights saw every person; the benchmarks' held-out scores come from
    twins trained without the held-out side, each with its reliability fit, loadable by name."""
    from app.pipeline.assets import FACEAPI_FT, FACEREC_FT, MINIXCEPTION_FT
    from app.pipeline.models import resolve_model
    from app.pipeline.reliability import load_reliability
    from benchmarks.shared import HELDOUT_DEFAULT, HELDOUT_MODELS, use_heldout_models

    monkeypatch.setenv("GROUPMOOD_MODELS_DIR", "no-such-folder")  # restored after the test
    use_heldout_models()
    twins = HELDOUT_DEFAULT.split("+")
    assert [resolve_model(name) for name in twins] == [HELDOUT_MODELS / f"{name}.pt" for name in twins]
    for twin, shipped in zip(twins, (FACEAPI_FT, MINIXCEPTION_FT, FACEREC_FT), strict=True):
        assert (HELDOUT_MODELS / f"{twin}.pt").read_bytes() != shipped.read_bytes()
    assert load_reliability(HELDOUT_DEFAULT).model == HELDOUT_DEFAULT
    assert load_reliability("minixception-ft-heldout").model == "minixception-ft-heldout"
    assert "Apache License" in (HELDOUT_MODELS / "LICENSE").read_text()


@pytest.mark.slow
def test_everyone_benchmark_scores_the_twin_against_the_recipe_with_more_people(tmp_path: Path) -> None:
    import shutil

    shutil.copytree(FACES, tmp_path / "faces-dev")
    out = run(
        "benchmarks.everyone", "--backbone", "minixception", "--epochs", "1", "--videos", "0",
        "--faces", str(tmp_path / "faces-dev"), "--out", str(tmp_path / "out"),
    )  # fmt: skip
    assert "trained on the training side + A: 1 epochs" in out
    report = json.loads((tmp_path / "out" / "everyone.json").read_text())
    rows = report["photos"]
    assert set(rows) == {f"faces-dev B, {k}, {m}" for k in ("alone", "ensemble") for m in ("twin", "plus A")}
    assert len({r["n"] for r in rows.values()}) == 1 and rows["faces-dev B, alone, twin"]["n"] > 0
    # the new ensemble reads with the twin ensemble's reliability fit
    from benchmarks.shared import HELDOUT_DEFAULT

    models = tmp_path / "out" / "models"
    twin = HELDOUT_DEFAULT.replace("+", "_")  # faceapi-ft-heldout_minixception-ft-heldout_facerec-heldout
    plus = twin.replace("minixception-ft-heldout", "minixception-plus-a")
    fits = [models / f"reliability-{n}.json" for n in (plus, twin)]
    assert fits[0].read_text() == fits[1].read_text()
    assert (models / "minixception-plus-a.pt").is_file()


def test_identity_benchmark_scores_distances_as_roc_and_error_rates() -> None:
    import numpy as np

    from benchmarks.identity import rates, roc, shrink

    apart = roc(np.array([0.1, 0.2, 0.3]), np.array([0.7, 0.8]))
    assert apart["auc"] == 1.0 and apart["eer"] == 0.0 and 0.3 <= apart["eer_threshold"] < 0.7
    assert roc(np.array([0.9]), np.array([0.1, 0.2]))["auc"] == 0.0
    assert roc(np.array([0.5, 0.5]), np.array([0.5]))["auc"] == 0.5  # ties count half
    assert rates(np.array([0.2, 0.7]), np.array([0.5, 0.9, 0.6]), 0.6) == {"far": 2 / 3, "frr": 0.5}
    crop = np.random.default_rng(0).integers(0, 256, (100, 80, 3), dtype=np.uint8)
    small = shrink(crop, 24)
    assert small.shape == crop.shape and not np.array_equal(small, crop)
    assert shrink(crop, 0) is crop


def test_a_walkthrough_at_30_fps_films_the_same_scenes_as_at_15(tmp_path: Path) -> None:
    """The same seed at two rates: the same groups, changes (who, to whom, when) and face heights (a
    benchmark comparing 15 and 30 fps then compares the rates, not two scene draws)."""
    import cv2
    import numpy as np

    from benchmarks.synth import Person, make_walkthrough

    rng = np.random.default_rng(3)
    people = [
        Person(rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), label, f"p{i}_{label}.jpg")
        for i, label in enumerate(["happy", "sad", "neutral", "angry", "happy", "neutral", "fear", "surprise"] * 2)
    ]
    walks = {
        fps: make_walkthrough(people, tmp_path / f"w{fps}.mp4", seed=5, seconds_per_group=1.0, fps=fps)
        for fps in (15.0, 30.0)
    }
    noisy = make_walkthrough(people, tmp_path / "noisy.mp4", seed=5, seconds_per_group=1.0, noise_seed=1)

    def scene(walk, fps: float) -> tuple[object, ...]:  # type: ignore[no-untyped-def]
        changes = tuple(
            (c.person, c.before, c.after, c.same_identity, round((c.frame - 1) / fps, 1)) for c in walk.changes
        )
        firsts = [next(f for f in walk.frames if f.group == g) for g in (1, 2, 3)]
        heights = [x.y + x.h / 2 for f in firsts for x in f.faces]  # where each face sits as its group comes into view
        return changes, np.array(heights)

    def same(a, b) -> bool:  # type: ignore[no-untyped-def]
        # the shake moves a face a few pixels from frame to frame; the groups' heights differ by tens
        return bool(a[0] == b[0] and a[1].shape == b[1].shape and np.allclose(a[1], b[1], atol=8))

    assert len(walks[30.0].frames) == 2 * len(walks[15.0].frames)
    assert same(scene(walks[15.0], 15.0), scene(walks[30.0], 30.0))
    assert walks[30.0].current and walks[15.0].current
    assert len(walks[15.0].changes) == 3
    # another noise seed: the same scenes, other pixels
    assert same(scene(noisy, 15.0), scene(walks[15.0], 15.0))
    first = [cv2.VideoCapture(str(w.path)).read()[1].astype(int) for w in (walks[15.0], noisy)]
    assert np.abs(first[0] - first[1]).mean() > 1.0


def test_share_estimators_count_soften_and_correct() -> None:
    import numpy as np

    from app.pipeline.types import FrameResult, Valence
    from benchmarks.share_estimators import adjusted, counted, predominant, soft

    def frame(emotion: Valence | None, mass: tuple[float, float, float]) -> FrameResult:
        return FrameResult(1, 0.0, None, (), emotion, mass)

    frames = [frame(Valence.POSITIVE, (0.6, 0.3, 0.1))] * 3 + [frame(Valence.NEGATIVE, (0.2, 0.3, 0.5))]
    frames.append(frame(None, (0.0, 0.0, 0.0)))  # no face: not counted by any estimator
    assert np.allclose(counted(frames), [0.75, 0.0, 0.25])
    assert np.allclose(soft(1.0)(frames), [0.5, 0.3, 0.2])
    sharp = soft(0.05)(frames)  # a low temperature tends to the count
    assert sharp is not None and np.allclose(sharp, [0.75, 0.0, 0.25], atol=0.01)
    assert np.allclose(adjusted(np.eye(3))(frames), [0.75, 0.0, 0.25])  # a perfect reader: nothing to correct
    # a reader that reads half the negative frames as positive: the count is corrected back
    reader = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.0, 0.5]])
    assert np.allclose(adjusted(reader)(frames), [0.5, 0.0, 0.5])
    assert counted([frame(None, (0.0, 0.0, 0.0))]) is None
    assert predominant((0.4, 0.2, 0.4)) is Valence.POSITIVE  # ties as the product breaks them


def test_walkthrough_groups_take_turns_or_draw_their_moods() -> None:
    import numpy as np

    from app.pipeline.types import Valence
    from benchmarks.synth import Person, make_groups

    labels = ["happy", "sad", "neutral", "angry", "surprise", "fear"]
    people = [Person(np.zeros((8, 8, 3), np.uint8), label, f"p{i}.jpg") for i, label in enumerate(labels * 4)]
    turns = [g.valence for g in make_groups(people, 9, np.random.default_rng(1))]
    assert turns == [Valence.POSITIVE, Valence.NEGATIVE, Valence.NEUTRAL] * 3
    drawn = [g.valence for g in make_groups(people, 30, np.random.default_rng(1), "random")]
    assert set(drawn) == set(Valence) and drawn[:9] != turns  # every mood, not in turns
    runs = [drawn[i : i + 3] for i in range(0, 30, 3)]
    assert any(len(set(r)) < 3 for r in runs)  # some recordings have two groups of one mood
    with pytest.raises(ValueError, match="moods"):
        make_groups(people, 3, np.random.default_rng(1), "sorted")


def test_a_far_photo_is_the_whole_photo_shrunk_until_its_face_is_the_height_asked() -> None:
    import numpy as np

    from app.pipeline.types import FaceBox
    from benchmarks.far_photos import far

    photo = np.random.default_rng(0).integers(0, 255, (250, 250, 3), dtype=np.uint8)
    small, box = far(photo, FaceBox(70, 60, 100, 125, 0.9), 25, np.random.default_rng(1))
    assert small.shape == (50, 50, 3)  # the whole photo shrunk by 25 / 125
    assert (box.x, box.y, box.w, box.h) == pytest.approx((14, 12, 20, 25))


@pytest.mark.slow
def test_far_photos_benchmark_reads_every_height_and_margin(tmp_path: Path, shared: Path) -> None:
    out = run(
        "benchmarks.far_photos", "--heights", "24", "--margins", "0", "0.2", "--extra", "20",
        "--faces", str(FACES_DEV), "--out", str(tmp_path / "far.json"),
    )  # fmt: skip
    doc = json.loads((tmp_path / "far.json").read_text())
    assert set(doc["results"]) == {"24px margin 0", "24px margin 0.2"}
    assert doc["photos"]["faces-extra"] == 20 and doc["photos"]["faces-dev"] > 400
    assert "24      0" in out


def test_the_real_clips_labels_leave_the_unclear_frames_out() -> None:
    from benchmarks.real_clip import truth

    assert [truth("WolfgangLanger_Pexels.mp4", n) for n in (1, 144, 145, 246, 247, 472, 473)] == [
        "negative", "negative", None, None, "positive", "positive", None,
    ]  # fmt: skip
    assert [truth("single_face.mp4", n) for n in (17, 18, 19, 20)] == ["neutral", None, None, "positive"]


def test_a_real_clip_config_names_pipeline_fields() -> None:
    from app.pipeline.config import PipelineConfig
    from benchmarks.real_clip import parse_config

    name, config = parse_config("tight:frame_crop_margin=0.1,smooth_tau_s=0", PipelineConfig())
    assert name == "tight" and config.frame_crop_margin == 0.1 and config.smooth_tau_s == 0.0
    assert parse_config("default", PipelineConfig())[1] == PipelineConfig()
    with pytest.raises(AttributeError):
        parse_config("x:no_such_field=1", PipelineConfig())


@pytest.mark.slow
def test_real_clip_benchmark_scores_each_label(tmp_path: Path, shared: Path) -> None:
    out = run(
        "benchmarks.real_clip", "--scales", "0.3", "--configs", "default", "off:smooth_tau_s=0",
        "--out", str(tmp_path / "real.json"),
    )  # fmt: skip
    rows = json.loads((tmp_path / "real.json").read_text())["rows"]
    assert [(r["clip"], r["config"]) for r in rows] == [
        ("WolfgangLanger_Pexels.mp4", "default"), ("WolfgangLanger_Pexels.mp4", "off"),
        ("single_face.mp4", "default"), ("single_face.mp4", "off"),
    ]  # fmt: skip
    assert rows[0]["negative"].endswith("/144") and rows[0]["positive"].endswith("/226")
    assert rows[2]["neutral"].endswith("/17") and rows[2]["positive"].endswith("/53")
    assert 60 < rows[0]["face_px"] < 120  # the clip's ~300 px face at 0.3
    assert "single_face.mp4" in out


def test_the_readers_negative_prior_moves_mass_to_the_negative_labels_and_keeps_rows_summing_to_one() -> None:
    import numpy as np

    from app.pipeline.classify.runtime import make_classifier
    from app.pipeline.types import EMOTIONS, VALENCE_OF, Valence
    from app.training.faces import FaceCropper
    from benchmarks.reader import PriorShifted

    crops, unreadable = FaceCropper().crops(sorted((FACES / "images").iterdir()))
    assert crops and not unreadable
    reader = make_classifier("minixception")
    plain = reader.predict(crops)
    np.testing.assert_allclose(PriorShifted(reader, 1.0).predict(crops), plain, atol=1e-6)
    shifted = PriorShifted(reader, 3.0).predict(crops)
    assert shifted.shape == plain.shape and shifted.dtype == np.float32
    np.testing.assert_allclose(shifted.sum(1), 1, atol=1e-5)
    negative = np.array([VALENCE_OF[label] is Valence.NEGATIVE for label in EMOTIONS])
    assert (shifted[:, negative].sum(1) >= plain[:, negative].sum(1) - 1e-6).all()
    assert (shifted[:, negative].sum(1) > plain[:, negative].sum(1) + 1e-3).any()
    # the ratios within each valence are the same: only the prior between them moved
    np.testing.assert_allclose(
        shifted[:, negative] / shifted[:, negative].sum(1, keepdims=True),
        plain[:, negative] / plain[:, negative].sum(1, keepdims=True),
        atol=1e-5,
    )
    # a factor below 1 moves mass the other way
    assert (PriorShifted(reader, 0.5).predict(crops)[:, negative].sum(1) <= plain[:, negative].sum(1) + 1e-6).all()


def test_the_equal_stacker_is_the_engines_ensemble_and_a_fitted_one_leans_on_the_informative_network() -> None:
    import numpy as np

    from app.pipeline.classify.runtime import make_classifier
    from app.pipeline.types import EMOTIONS
    from app.training.faces import FaceCropper
    from benchmarks.stacking import StackedReader, Stacker, fit_stacker

    crops, unreadable = FaceCropper().crops(sorted((FACES / "images").iterdir()))
    assert crops and not unreadable
    ensemble = make_classifier("minixception+minixception-ft")
    np.testing.assert_allclose(
        StackedReader(ensemble, Stacker.equal(2)).predict(crops), ensemble.predict(crops), atol=1e-5
    )
    # network 0 sees the label (with noise), network 1 is noise: the fit must trust network 0
    rng = np.random.default_rng(0)
    labels = rng.integers(0, len(EMOTIONS), 3000)
    informative = rng.normal(0, 1, (3000, len(EMOTIONS)))
    informative[np.arange(3000), labels] += 2.0
    noise = rng.normal(0, 1, (3000, len(EMOTIONS))) * 3
    logp = np.stack([informative, noise], axis=1)
    logp -= np.log(np.exp(logp).sum(axis=2, keepdims=True))
    for kind in ("member", "class"):
        fitted = fit_stacker(logp, labels, kind)
        assert (fitted.weights[0] > fitted.weights[1] + 0.1).all(), (kind, fitted.weights)
        right = np.mean(fitted.combine(logp).argmax(1) == labels)
        assert right > np.mean(Stacker.equal(2).combine(logp).argmax(1) == labels) + 0.05
        np.testing.assert_allclose(fitted.combine(logp).sum(1), 1, atol=1e-9)
    with pytest.raises(ValueError, match="kind"):
        fit_stacker(logp, labels, "matrix")


def test_stacking_halves_keep_each_identity_on_one_side() -> None:
    import numpy as np

    from benchmarks.stacking import identity_halves
    from benchmarks.synth import Person

    blank = np.zeros((4, 4, 3), np.uint8)
    people = [Person(blank, "happy", f) for f in ("Ann_0001.jpg", "Ann_0002.jpg", "Bob_0001.jpg", "Cy_0003.jpg")]
    halves = identity_halves(people, ["Ann", "Bob", "Cy"])
    assert [p.file for p in halves["A"]] == ["Ann_0001.jpg", "Ann_0002.jpg", "Cy_0003.jpg"]
    assert [p.file for p in halves["B"]] == ["Bob_0001.jpg"]
