"""Site adapter files, loading them by name, and the model store around them."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from app.pipeline.classify import make_classifier
from app.pipeline.classify.adapter import ADAPTER_FORMAT, AdaptedClassifier, adapted_probs, parse_adapter, save_adapter
from app.pipeline.classify.runtime import TorchEmotionClassifier
from app.pipeline.model_store import (
    list_models,
    model_file,
    model_info,
    register_adapter,
    remove_model,
    site_model_name,
)
from app.pipeline.models import DEFAULT_MODEL, REGISTERED_NAME, ModelError, check_model_name
from app.pipeline.reliability import load_reliability
from tests.conftest import FACES

PARENT = "minixception"


@pytest.fixture
def registry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("GROUPMOOD_MODELS_DIR", str(tmp_path))
    return tmp_path


@pytest.fixture(scope="module")
def crops() -> list[np.ndarray]:
    images = [cv2.imread(str(p)) for p in sorted((FACES / "images").glob("*.jpg"))[:8]]
    return [i for i in images if i is not None]


def skewed() -> tuple[np.ndarray, np.ndarray]:
    W = np.eye(7) + 0.1 * np.arange(49).reshape(7, 7) / 49
    b = np.linspace(-0.5, 0.5, 7)
    return W, b


def test_the_file_round_trips_and_loads_with_weights_only(tmp_path: Path) -> None:
    W, b = skewed()
    path = tmp_path / "site-a.pt"
    save_adapter(path, name="site-a", parent=PARENT, W=W, b=b, meta={"site": "A", "labels": 40, "recordings": [1, 2]})
    blob = torch.load(path, map_location="cpu", weights_only=True)
    assert blob["format"] == ADAPTER_FORMAT and blob["parent"] == PARENT
    adapter = parse_adapter(blob, path)
    np.testing.assert_allclose(adapter.W, W, atol=1e-6)
    np.testing.assert_allclose(adapter.b, b, atol=1e-6)
    assert (adapter.name, adapter.meta["recordings"]) == ("site-a", [1, 2])
    assert not list(tmp_path.glob(".*.tmp"))


def test_identity_adapter_reads_as_the_parent(crops: list[np.ndarray]) -> None:
    parent = make_classifier(PARENT)
    adapted = AdaptedClassifier(parent, np.eye(7), np.zeros(7), name="same")
    np.testing.assert_allclose(adapted.predict(crops), parent.predict(crops), atol=1e-5)
    assert adapted.batch_size == parent.batch_size and adapted.predict([]).shape == (0, 7)


def test_a_registered_adapter_loads_by_name(registry: Path, crops: list[np.ndarray]) -> None:
    W, b = skewed()
    save_adapter(registry / "site-b.pt", name="site-b", parent=PARENT, W=W, b=b, meta={})
    assert check_model_name("site-b", registry) == "site-b"
    model = make_classifier("site-b")
    assert isinstance(model, AdaptedClassifier) and model.name == "site-b"
    parent = make_classifier(PARENT).predict(crops)
    expected = adapted_probs(W, b, np.log(np.maximum(parent, 1e-6)))
    np.testing.assert_allclose(model.predict(crops), expected, atol=1e-5)
    assert not np.allclose(model.predict(crops), parent, atol=1e-3)
    ensemble = make_classifier(f"site-b+{PARENT}")  # an adapter may be an ensemble's member
    assert ensemble.predict(crops).shape == (len(crops), 7)


def test_an_adapter_of_an_adapter_is_refused(registry: Path) -> None:
    save_adapter(registry / "site-c.pt", name="site-c", parent=PARENT, W=np.eye(7), b=np.zeros(7), meta={})
    save_adapter(registry / "site-d.pt", name="site-d", parent="site-c", W=np.eye(7), b=np.zeros(7), meta={})
    with pytest.raises(ModelError, match="itself an adapter; adapt the site again from a bundled or trained model"):
        make_classifier("site-d")


def test_an_adapter_names_its_parent_never_a_path(registry: Path) -> None:
    with pytest.raises(ModelError, match="must be a model name"):
        save_adapter(registry / "x.pt", name="x", parent="/tmp/evil.pt", W=np.eye(7), b=np.zeros(7), meta={})
    torch.save(
        {"format": ADAPTER_FORMAT, "name": "y", "parent": "../y.pt", "W": torch.eye(7), "b": torch.zeros(7)},
        registry / "y.pt",
    )
    with pytest.raises(ModelError, match="not a path"):
        make_classifier("y")


@pytest.mark.parametrize(
    ("blob", "message"),
    [
        ({"format": ADAPTER_FORMAT, "name": "z", "parent": PARENT, "b": torch.zeros(7)}, "no 'W'"),
        ({"format": ADAPTER_FORMAT, "name": "z", "parent": PARENT, "W": torch.eye(3), "b": torch.zeros(7)}, "W is"),
        ({"format": ADAPTER_FORMAT, "name": "z", "parent": 7, "W": torch.eye(7), "b": torch.zeros(7)}, "wrong type"),
    ],
)
def test_a_broken_adapter_file_names_the_fix(registry: Path, blob: dict[str, object], message: str) -> None:
    torch.save(blob, registry / "z.pt")
    with pytest.raises(ModelError, match=message) as caught:
        make_classifier("z")
    assert "groupmood adapt --site NAME" in str(caught.value) and "groupmood models remove" in str(caught.value)
    with pytest.raises(ModelError, match="a site adapter, not a network"):
        TorchEmotionClassifier.from_file(registry / "z.pt")


class Result:
    """What register_adapter needs of an AdaptResult."""

    n_labels = 42
    W = np.eye(7, dtype=np.float32)
    b = np.zeros(7, dtype=np.float32)

    def figures(self) -> dict[str, object]:
        return {"gain": 0.1, "won": True, "labels": 42}


def test_the_store_lists_registers_and_removes(registry: Path) -> None:
    names = [m.name for m in list_models(registry)]
    assert names[0] == DEFAULT_MODEL and all(m.bundled for m in list_models(registry))
    info = register_adapter(registry, "site-e", Result(), PARENT, "E", {"recordings": [3]})
    assert json.loads((registry / "site-e.json").read_text())["recordings"] == [3]
    assert (info.kind, info.parent, info.site, info.score, info.bundled) == (
        "adapted",
        PARENT,
        "E",
        Result().figures(),
        False,
    )
    assert info.size_bytes == (registry / "site-e.pt").stat().st_size and info.created_at
    assert [m.name for m in list_models(registry)][-1] == "site-e"
    assert model_info(registry, "site-e") == info
    assert model_file(registry, "site-e") == registry / "site-e.pt"
    again = register_adapter(registry, "site-e", Result(), PARENT, "E", {"recordings": [3, 4]})  # a new version
    assert json.loads((registry / "site-e.json").read_text())["recordings"] == [3, 4] and again.name == "site-e"
    with pytest.raises(ModelError, match="bundled with groupmood and cannot be removed"):
        remove_model(registry, "faceapi-ft")
    with pytest.raises(ModelError, match="nothing to export"):
        model_file(registry, "minixception")
    remove_model(registry, "site-e")
    assert not list(registry.iterdir())
    with pytest.raises(ModelError, match=r"no model named 'site-e'; the models are: faceapi-ft\+minixception-ft"):
        model_info(registry, "site-e")
    with pytest.raises(ModelError, match="the registered models are: none"):
        remove_model(registry, "site-e")
    with pytest.raises(ModelError, match="cannot name a registered model"):
        register_adapter(registry, "../x", Result(), PARENT, "E", {})


def test_an_adapter_uses_its_parents_reliability_fit(registry: Path) -> None:
    register_adapter(registry, "site-f", Result(), "faceapi-ft+minixception-ft", "F", {})
    assert load_reliability("site-f") == load_reliability("faceapi-ft+minixception-ft")
    assert load_reliability("site-f") != load_reliability("no-such-model")  # the default fit


@pytest.mark.parametrize(
    ("site", "name"),
    [
        ("Science Museum", "site-science-museum"),
        ("Musée d'Orsay", "site-musee-d-orsay"),
        ("東京", None),
        ("x" * 200, None),
    ],
)
def test_site_model_names_are_registered_names(site: str, name: str | None) -> None:
    made = site_model_name(site)
    assert REGISTERED_NAME.fullmatch(made) and made.startswith("site-")
    assert name is None or made == name
    assert site_model_name(site) == made  # stable
