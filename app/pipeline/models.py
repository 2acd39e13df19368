"""Emotion models by name or path (no torch here: the web process validates names with it)."""

from __future__ import annotations

import os
import re
from pathlib import Path

from app.pipeline.assets import FACEAPI_FT, FACEAPI_MANIFEST, FACEREC_FT, MINIXCEPTION_FT

#: names that need no file: the bundled models
BUNDLED = ("minixception", "minixception-ft", "faceapi", "faceapi-ft", "facerec-ft")
#: the default method's model (PipelineConfig.model; the paper's method reads with minixception)
DEFAULT_MODEL = "faceapi-ft+minixception-ft+facerec-ft"
#: what a user picks from (the dashboard's lists), the default first: name -> what it is
CHOICES: dict[str, str] = {
    DEFAULT_MODEL: "the two fine-tuned networks and the face recognition head together (default)",
    "faceapi-ft+minixception-ft": "the two fine-tuned networks without the head (the default before): about 10% faster",
    "faceapi-ft": "face-api.js network, fine-tuned",
    "minixception-ft": "mini-Xception, fine-tuned",
    "faceapi": "face-api.js network, as published",
    "minixception": "mini-Xception, FER2013 (the paper's)",
}


class ModelError(Exception):
    """A model file the engine cannot use; the message says why."""


#: a registered model's name (``train --register NAME``): no slash, no dot first, so never a path
REGISTERED_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


def models_dir() -> Path:
    """Where registered models live: $GROUPMOOD_MODELS_DIR, else the data folder's ``models/``
    ($GROUPMOOD_DATA_DIR, which ``--data`` sets; default ./groupmood-data)."""
    if os.environ.get("GROUPMOOD_MODELS_DIR"):
        return Path(os.environ["GROUPMOOD_MODELS_DIR"])
    return Path(os.environ.get("GROUPMOOD_DATA_DIR") or "groupmood-data") / "models"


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
    if model == "facerec-ft":
        return FACEREC_FT
    path = Path(model)
    if path.suffix == ".pt" or path.exists():
        return path
    registered = models_dir() / f"{model}.pt"
    if registered.exists():
        return registered
    raise ModelError(
        f"unknown emotion model {model!r}: not {', '.join(BUNDLED)}, not a file, and not registered in {models_dir()}"
    )


def available_models(registry: Path | None = None) -> dict[str, str]:
    """The bundled choices, then each model registered in ``registry`` (default :func:`models_dir`;
    ``train --register``, ``groupmood adapt``): name -> what it is."""
    from app.pipeline.model_store import list_models

    return {m.name: m.description for m in list_models(registry or models_dir())}


def check_model_name(model: str, registry: Path | None = None) -> str:
    """A model as a request (upload, re-analysis, live hello) may name it: a bundled or registered
    name, or several joined by ``+``; never a path (paths are the operator's: CLI and settings).
    Nothing is opened: a registered name is only looked up in ``registry``."""
    directory = registry or models_dir()
    for member in model.split("+"):
        if member in BUNDLED:
            continue
        if REGISTERED_NAME.fullmatch(member) and (directory / f"{member}.pt").is_file():
            continue
        names = ", ".join(n for n in available_models(directory) if "+" not in n)
        raise ModelError(
            f"unknown emotion model {member!r}: name one of {names} (or several joined by +); "
            "a request names a model, never a file: register a file with groupmood train --register NAME"
        )
    return model
