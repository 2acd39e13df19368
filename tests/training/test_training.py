"""Dataset tools, training (one epoch on a handful of real faces), model files, evaluation."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from app.cli import main
from app.pipeline.classify import MODEL_FORMAT, TorchEmotionClassifier, VGGFace, make_classifier
from app.pipeline.model_store import model_info
from app.pipeline.models import DEFAULT_MODEL, ModelError
from app.pipeline.types import EMOTIONS
from app.training.data import DatasetError, Sample, import_labels, read_folder, split
from app.training.train import TrainConfig, train
from tests.conftest import FACES, VIDEOS


def small_folder(
    root: Path, per_class: int = 6, labels: tuple[str, ...] = ("happiness", "sadness", "neutral", "surprise")
) -> Path:
    """A few real faces-dev photos per class, in the folder layout."""
    with (FACES / "labels.csv").open() as f:
        rows = list(csv.DictReader(f))
    names = {"happiness": "happy", "sadness": "sad", "neutral": "neutral", "surprise": "surprise", "anger": "angry"}
    for label in labels:
        picked = [r["image"] for r in rows if r["emotion"] == label][:per_class]
        (root / names[label]).mkdir(parents=True)
        for name in picked:
            shutil.copyfile(FACES / "images" / name, root / names[label] / name)
    return root


def test_import_maps_labels_and_says_what_it_skipped(tmp_path: Path) -> None:
    labels = tmp_path / "labels.csv"
    labels.write_text(
        "image,emotion\nBob_Huggins_0001.jpg,anger\nmissing.jpg,happiness\nx.jpg,contempt\n"
        "George_W_Bush_0503.jpg,HAPPINESS\n"
    )
    counts, skipped = import_labels(labels, FACES / "images", tmp_path / "out")
    assert dict(counts) == {"angry": 1, "happy": 1}
    assert (tmp_path / "out" / "angry" / "Bob_Huggins_0001.jpg").is_file()
    assert any("missing.jpg" in s and "no such image" in s for s in skipped)
    assert any("contempt" in s for s in skipped)


def test_folder_errors_are_clear(tmp_path: Path) -> None:
    (tmp_path / "happy").mkdir()
    with pytest.raises(DatasetError, match="has no images"):
        read_folder(tmp_path)
    (tmp_path / "joyous_mood").mkdir()
    with pytest.raises(DatasetError, match="not an emotion label"):
        read_folder(tmp_path)


def test_split_keeps_each_person_on_one_side() -> None:
    samples = [Sample(Path(f"{name}_{i:04d}.jpg"), "happy") for name in "ABCDEFGHIJKLMNOPQRST" for i in range(3)]
    train_s, val_s = split(samples, 0.3)
    assert {s.group for s in train_s}.isdisjoint({s.group for s in val_s})
    assert 0 < len(val_s) < len(samples)
    assert split(samples, 0.3) == (train_s, val_s)  # deterministic


def test_train_one_epoch_writes_a_loadable_model_and_a_report(tmp_path: Path) -> None:
    data = small_folder(tmp_path / "faces")
    out = tmp_path / "model.pt"
    report = train(data, out, TrainConfig(epochs=1, val_split=0.3), quiet=True)
    assert report.labels == ("happy", "sad", "surprise", "neutral")
    for name in ("curves.png", "confusion.png", "metrics.json", "settings.json", "labels.txt"):
        assert (report.report_dir / name).is_file()
    blob = torch.load(out, weights_only=True)
    assert blob["format"] == MODEL_FORMAT and blob["labels"] == list(report.labels)
    assert blob["preprocess"] == {"size": 64, "color": "gray", "scale": "minus1_1"}
    classifier = make_classifier(str(out))
    probs = classifier.predict([np.full((80, 80, 3), 128, np.uint8)])
    assert probs.shape == (1, 7)
    assert probs[0, EMOTIONS.index("angry")] == 0.0  # not among the model's labels
    assert abs(probs.sum() - 1) < 1e-5


def test_the_model_runs_in_analyze(tmp_path: Path) -> None:
    data = small_folder(tmp_path / "faces")
    out = tmp_path / "mine.pt"
    args = ["train", str(data), "--epochs", "1", "--out", str(out), "--quiet", "--register", "mine"]
    assert main([*args, "--data", str(tmp_path / "data")]) == 0
    assert main(["compare", str(VIDEOS / "single_face.mp4"), "--model", "minixception", "--model", str(out)]) == 0
    registered = model_info(tmp_path / "data" / "models", "mine")  # with its NAME.json
    assert (registered.kind, registered.parent, registered.bundled) == ("trained", "minixception", False)
    assert registered.created_at and registered.score and registered.size_bytes == out.stat().st_size


def test_training_on_a_bad_folder_writes_nothing(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "faces" / "happy").mkdir(parents=True)
    out = tmp_path / "model.pt"
    assert main(["train", str(tmp_path / "faces"), "--out", str(out), "--quiet"]) == 2
    assert "has no images" in capsys.readouterr().err
    assert not out.exists()


def test_a_model_file_of_the_wrong_kind(tmp_path: Path) -> None:
    text = tmp_path / "notes.pt"
    text.write_text("hello")
    with pytest.raises(ModelError, match="not a groupmood model file"):
        TorchEmotionClassifier.from_file(text)
    plain = tmp_path / "plain.pt"
    torch.save({"conv1.weight": torch.zeros(1)}, plain)
    with pytest.raises(ModelError, match="groupmood.model/1"):
        TorchEmotionClassifier.from_file(plain)
    odd = tmp_path / "odd.pt"
    torch.save({"format": MODEL_FORMAT, "arch": "minixception", "labels": ["joy", "gloom"], "state_dict": {}}, odd)
    with pytest.raises(ModelError):
        TorchEmotionClassifier.from_file(odd)
    with pytest.raises(ModelError, match="unknown emotion model"):
        make_classifier("no-such-model")


def vgg_face_port_state(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random weights with the VGG-Face port's key names and shapes (conv1_1.weight ... conv5_3.bias).
    Its fc6-fc8 keys are left out to keep the file small: the loader ignores them."""
    g = torch.Generator().manual_seed(seed)
    state = {}
    for name, (cin, cout) in zip(VGGFace.NAMES, VGGFace.CONVS, strict=True):
        state[f"{name}.weight"] = torch.randn(cout, cin, 3, 3, generator=g) * (2 / (9 * cin)) ** 0.5
        state[f"{name}.bias"] = torch.zeros(cout)
    return state


def test_vggface_loads_port_weights_and_trains_its_head(tmp_path: Path) -> None:
    weights = tmp_path / "vgg_face_dag.pth"
    state = vgg_face_port_state()
    torch.save(state, weights)
    data = small_folder(tmp_path / "faces", per_class=3, labels=("happiness", "sadness"))
    out = tmp_path / "vgg.pt"
    report = train(
        data, out, TrainConfig(backbone="vggface", epochs=1, val_split=0.4, weights=str(weights)), quiet=True
    )
    loaded = make_classifier(str(out))
    assert isinstance(loaded, TorchEmotionClassifier)
    assert torch.equal(loaded.net.conv3_2.weight.contiguous(), state["conv3_2.weight"])  # the backbone, untouched
    assert loaded.predict([np.zeros((50, 50, 3), np.uint8)]).shape == (1, 7)
    assert report.labels == ("happy", "sad")
    broken = dict(state)
    broken["conv5_3.weight"] = torch.zeros(3, 3, 3, 3)
    torch.save(broken, weights)
    with pytest.raises(ModelError, match="conv5_3.weight has shape"):
        train(data, tmp_path / "x.pt", TrainConfig(backbone="vggface", epochs=1, weights=str(weights)), quiet=True)


def test_evaluate_faces_and_stats_cli(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    data = small_folder(tmp_path / "faces")
    assert main(["dataset", "stats", str(data)]) == 0
    out = capsys.readouterr().out
    assert "24 images, 4 classes" in out and (data / "samples.png").is_file()
    assert main(["evaluate-faces", str(data), "--out", str(tmp_path / "ev")]) == 0
    out = capsys.readouterr().out
    assert "7-class accuracy" in out and "macro-F1" in out
    assert (tmp_path / "ev" / f"confusion_{DEFAULT_MODEL}.png").is_file()


def test_dataset_extract_from_a_real_video(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert (
        main(
            [
                "dataset",
                "extract",
                str(VIDEOS / "single_face.mp4"),
                "--label",
                "happiness",
                "--out",
                str(tmp_path / "ds"),
            ]
        )
        == 0
    )
    crops = sorted((tmp_path / "ds" / "happy").glob("*.jpg"))
    assert 1 <= len(crops) < 72  # near-identical consecutive crops were skipped
    assert "near-duplicates" in capsys.readouterr().out


def test_faceapi_head_and_full_training_write_loadable_models(tmp_path: Path, shared: Path) -> None:
    data = small_folder(tmp_path / "faces", per_class=4)
    head = train(
        data,
        tmp_path / "fa_head.pt",
        TrainConfig(backbone="faceapi", epochs=2, val_split=0.3, augmented_copies=1),
        quiet=True,
    )
    assert head.labels == ("happy", "sad", "surprise", "neutral")
    blob = torch.load(tmp_path / "fa_head.pt", weights_only=True)
    assert blob["arch"] == "faceapi" and blob["preprocess"]["size"] == 112
    base = TorchEmotionClassifier.faceapi()
    loaded = make_classifier(str(tmp_path / "fa_head.pt"))
    assert isinstance(loaded, TorchEmotionClassifier)
    assert torch.equal(loaded.net.dense2.conv1.pointwise.weight, base.net.dense2.conv1.pointwise.weight)  # frozen
    crops = [np.full((70, 50, 3), 90, np.uint8), np.zeros((40, 40, 3), np.uint8)]
    probs = loaded.predict(crops)
    assert probs.shape == (2, 7) and probs[:, EMOTIONS.index("angry")].max() == 0.0
    np.testing.assert_allclose(probs.sum(1), 1, atol=1e-5)
    full = tmp_path / "fa_full.pt"
    train(data, full, TrainConfig(backbone="faceapi", epochs=1, val_split=0.3, freeze_backbone=False), quiet=True)
    tuned = make_classifier(str(full))
    assert isinstance(tuned, TorchEmotionClassifier)
    assert not torch.equal(tuned.net.dense2.conv1.pointwise.weight, base.net.dense2.conv1.pointwise.weight)
    assert tuned.predict(crops).shape == (2, 7)


def test_augment_keeps_the_crop_shape_and_class_weights_are_bounded() -> None:
    from app.training.augment import augment
    from app.training.train import _class_weights

    rng = np.random.default_rng(0)
    crop = np.random.default_rng(1).integers(0, 256, (90, 70, 3), dtype=np.uint8)
    for scene_p in (0.0, 1.0):
        for _ in range(20):
            out = augment(crop, rng, scene_p, noise_p=0.5)
            assert out.shape == crop.shape and out.dtype == np.uint8
    balanced = _class_weights([0] * 90 + [1] * 10, 3)
    sqrt = _class_weights([0] * 90 + [1] * 10, 3, "sqrt")
    assert balanced is not None and sqrt is not None
    assert float(balanced[1] / balanced[0]) == pytest.approx(9.0) and float(sqrt[1] / sqrt[0]) == pytest.approx(3.0)
    assert _class_weights([0, 1], 2, "none") is None


def test_scene_crop_keeps_the_face_centred_and_shows_the_scene_past_the_photo() -> None:
    """A video frame's crop: the photo's centre stays in the middle, and windows that reach past
    the (tilted) photo show something that is not the photo."""
    from app.training.augment import scene_crop

    rng = np.random.default_rng(3)
    photo = np.full((80, 64, 3), 128, np.uint8)
    outs = [scene_crop(photo, rng) for _ in range(40)]
    assert all(o.shape == photo.shape and o.dtype == np.uint8 for o in outs)
    assert all((o[36:44, 28:36] == 128).all() for o in outs)
    assert sum(bool((o != 128).any()) for o in outs) >= 30
    gray = scene_crop(photo[:, :, 0], rng)
    assert gray.shape == (80, 64)
