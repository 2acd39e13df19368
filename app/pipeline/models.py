"""Emotion models by name or path (no torch here: the web process validates names with it)."""

from __future__ import annotations

import os
from pathlib import Path

from app.pipeline.assets import FACEAPI_FT, FACEAPI_MANIFEST, MINIXCEPTION_FT

#: names that need no file: the bundled models
BUNDLED = ("minixception", "minixception-ft", "faceapi", "faceapi-ft")
#: the default method's model (PipelineConfig.model; the paper's method reads with minixception)
DEFAULT_MODEL = "faceapi-ft+minixception-ft"
#: what a user picks from (the dashboard's lists), the default first: name -> what it is
CHOICES: dict[str, str] = {
    DEFAULT_MODEL: "both fine-tuned networks together (default)",
    "faceapi-ft": "face-api.js network, fine-tuned",
    "minixception-ft": "mini-Xception, fine-tuned",
    "faceapi": "face-api.js network, as published",
    "minixception": "mini-Xception, FER2013 (the paper's)",
}


class ModelError(Exception):
    """A model file the engine cannot use; the message says why."""


def models_dir() -> Path:
    """Where registered models live: $GROUPMOOD_MODELS_DIR, else ./groupmood-data/models."""
    return Path(os.environ.get("GROUPMOOD_MODELS_DIR", "groupmood-data/models"))


def resolve_model(model: str) -> Path | None:
    """A model name or path -> the file (None for the bundled minixception; faceapi's is its
    tfjs weights manifest). An ensemble (``a+b``) is checked member by member; None."""
    if "+" in model:
        for member in model.split("+"):
            resolve_model(member)
        return None
    if model == "minixception":
        return None
    if model == "minixception-ft":
        return MINIXCEPTION_FT
    if model == "faceapi":
        return FACEAPI_MANIFEST
    if model == "faceapi-ft":
        return FACEAPI_FT
    path = Path(model)
    if path.suffix == ".pt" or path.exists():
        return path
    registered = models_dir() / f"{model}.pt"
    if registered.exists():
        return registered
    raise ModelError(
        f"unknown emotion model {model!r}: not {', '.join(BUNDLED)}, not a file, and not registered in {models_dir()}"
    )


def available_models() -> dict[str, str]:
    """The bundled choices, then each model registered in :func:`models_dir` (``train --register``)."""
    found = dict(CHOICES)
    directory = models_dir()
    if directory.is_dir():
        for path in sorted(directory.glob("*.pt")):
            found.setdefault(path.stem, "registered (groupmood train --register)")
    return found
