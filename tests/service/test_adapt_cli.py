"""``groupmood adapt`` and ``groupmood models`` on a data folder with a small labelled recording of
real faces (the service's database, as `serve --data` keeps it)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from app.cli import main
from tests.service.adapt_site import PARENT, SiteVideo, add_recording, label, shuffled
from tests.service.conftest import make_client

SITE = "Hall 2"
MODEL = "site-hall-2"


def _site(data_dir: Path, hall: SiteVideo, labels: list[str]) -> None:
    with make_client(data_dir) as client:
        label(client, add_recording(client, site=SITE, video=hall.video, probs=hall.probs), labels)


@pytest.fixture(autouse=True)
def models_dir(monkeypatch: pytest.MonkeyPatch, data_dir: Path) -> None:
    """The commands point the engine at --data's models (GROUPMOOD_MODELS_DIR): undone after the test."""
    monkeypatch.setenv("GROUPMOOD_MODELS_DIR", str(data_dir / "models"))


def test_adapt_registers_the_site_model_and_models_lists_exports_and_removes_it(
    data_dir: Path, hall: SiteVideo, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    _site(data_dir, hall, hall.labels)
    assert main(["adapt", "--site", SITE, "--parent", PARENT, "--data", str(data_dir), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"{len(hall.labels)} labelled faces of {len(hall.labels) // 2} people" in out
    assert f"parent  {PARENT}: balanced valence accuracy" in out and "adapted: balanced" in out
    assert "gain +" in out and f"decision: better; registered as {MODEL}" in out

    assert main(["models", "list", "--data", str(data_dir)]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert listed[0].startswith("NAME") and any(line.split()[:2] == [MODEL, "adapted"] for line in listed)
    assert main(["models", "show", MODEL, "--data", str(data_dir)]) == 0
    assert '"site": "Hall 2"' in capsys.readouterr().out
    out_file = tmp_path / "out" / f"{MODEL}.pt"
    assert main(["models", "export", MODEL, "--out", str(out_file), "--data", str(data_dir)]) == 0
    assert torch.load(out_file, weights_only=True)["parent"] == PARENT

    with make_client(data_dir) as client:
        client.put("/api/v1/sites/Hall%202/model", json={"model": MODEL})
    assert main(["models", "remove", MODEL, "--data", str(data_dir)]) == 2
    assert "default model of site 'Hall 2'" in capsys.readouterr().err
    assert main(["models", "remove", "faceapi-ft", "--data", str(data_dir)]) == 2
    assert "cannot be removed" in capsys.readouterr().err
    with make_client(data_dir) as client:
        client.put("/api/v1/sites/Hall%202/model", json={"model": None})
    assert main(["models", "remove", MODEL, "--data", str(data_dir)]) == 0
    assert not (data_dir / "models" / f"{MODEL}.pt").exists()


def test_adapt_on_shuffled_labels_registers_nothing_and_says_why(
    data_dir: Path, hall: SiteVideo, capsys: pytest.CaptureFixture[str]
) -> None:
    _site(data_dir, hall, shuffled(hall.probs))
    assert main(["adapt", "--site", SITE, "--parent", PARENT, "--data", str(data_dir), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "decision: not better; nothing registered" in out and "nothing was registered" in out
    assert not (data_dir / "models" / f"{MODEL}.pt").exists()
    assert main(["adapt", "--site", "Nowhere", "--data", str(data_dir)]) == 2
    assert "known: 'Hall 2'" in capsys.readouterr().err
