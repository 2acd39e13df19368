"""Where the tests' data is: small real files shipped in tests/data/, and the shared data folder.

The shared folder is resolved in one place (``benchmarks/shared.py``: ``GROUPMOOD_SHARED``, else ``../shared``);
tests that need it take the ``shared`` fixture and are skipped, naming the folder, when it is missing.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.shared import faces_dev, shared_dir

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
#: the real short videos and the group photo (copies of the shared ones, shipped with their licence)
VIDEOS = DATA / "videos"
#: 26 labelled faces-dev photos in the faces-dev layout (labels.csv + images/)
FACES = DATA / "faces"
SHARED = shared_dir()
#: the whole faces-dev set (1,155 photos): only in the shared folder
FACES_DEV = faces_dev()


@pytest.fixture(scope="session")
def shared() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"needs the shared data folder {SHARED}, which is missing (set GROUPMOOD_SHARED to it)")
    return SHARED
