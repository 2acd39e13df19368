"""Emotion models by name or path (no torch here: the web process validates names with it)."""

from __future__ import annotations

import os
from pathlib import Path

from app.pipeline.assets import FACEAPI_FT, FACEAPI_MANIFEST, MINIXCEPTION_FT

#: names that need no file: the bundled models
BUNDLED = ("minixception", "minixception-ft", "faceapi", "faceapi-ft")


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
