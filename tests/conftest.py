from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GROUPMOOD_SHARED", ROOT.parent / "shared"))
VIDEOS = SHARED / "data" / "videos"
FACES = SHARED / "data" / "faces-dev"


@pytest.fixture(scope="session")
def shared() -> Path:
    if not SHARED.is_dir():
        pytest.fail(f"the shared data folder is missing: {SHARED} (set GROUPMOOD_SHARED)")
    return SHARED
