"""The one place that says where the shared data folder is, for the benchmarks and the tests alike.

``GROUPMOOD_SHARED`` if it is set, else ``../shared`` beside the project folder (where every developer
and CI has it). The folder holds the faces-dev photos and the real videos; a fresh clone may not have it.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def shared_dir() -> Path:
    """The shared data folder (it may not exist: callers check, and say how to get it)."""
    env = os.environ.get("GROUPMOOD_SHARED")
    return Path(env).expanduser() if env else ROOT.parent / "shared"


def faces_dev() -> Path:
    """The labelled faces-dev photos (``labels.csv`` + ``images/``) the benchmarks make their data from."""
    return shared_dir() / "data" / "faces-dev"


#: the shipped models' held-out twins: the same recipes trained without the held-out people of
#: benchmarks/finetune.py's split (the shipped ones are trained on everyone), read by name once
#: use_heldout_models() has registered this folder
HELDOUT_MODELS = ROOT / "benchmarks" / "models"
#: the default ensemble's held-out twin, what the accuracy benchmarks read held-out people with
HELDOUT_DEFAULT = "faceapi-ft-heldout+minixception-ft-heldout+facerec-heldout"


def use_heldout_models() -> None:
    """Make the held-out twins (``faceapi-ft-heldout``, ``minixception-ft-heldout``) loadable by name,
    with their reliability fits, for this process and its children."""
    os.environ["GROUPMOOD_MODELS_DIR"] = str(HELDOUT_MODELS)
