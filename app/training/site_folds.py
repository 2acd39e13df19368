"""Cross-validation folds of a site's labelled faces: a person is never on both sides of a fold."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from app.training.adapt import SiteFace

Folds = list[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]]


def group_keys(faces: Sequence[SiteFace]) -> list[tuple[int, int]]:
    """Each face's group: (recording, person); a face with no person is a group of its own."""
    return [(f.recording_id, f.person if f.person is not None else -1 - i) for i, f in enumerate(faces)]


def group_folds(faces: Sequence[SiteFace], k: int, seed: int) -> Folds:
    """Up to ``k`` (train, test) index pairs; every (recording, person) is in exactly one test fold
    and never in its own fold's train side. Groups are dealt, biggest first (ties in a seeded
    order), to the fold with the fewest faces so far, so folds are about the same size."""
    keys = group_keys(faces)
    members: dict[tuple[int, int], list[int]] = {}
    for i, key in enumerate(keys):
        members.setdefault(key, []).append(i)
    groups = list(members.values())
    order = np.random.default_rng(seed).permutation(len(groups))
    ranked = sorted(order.tolist(), key=lambda g: -len(groups[g]))  # stable: the seeded order breaks ties
    k = max(1, min(k, len(groups)))
    folds: list[list[int]] = [[] for _ in range(k)]
    for g in ranked:
        min(folds, key=len).extend(groups[g])
    everyone = np.arange(len(faces))
    out: Folds = []
    for fold in folds:
        test = np.asarray(sorted(fold), dtype=np.int64)
        out.append((np.setdiff1d(everyone, test).astype(np.int64), test))
    return out


def recording_folds(faces: Sequence[SiteFace]) -> Folds:
    """One fold a recording: fit on the others, score on it."""
    recordings = np.asarray([f.recording_id for f in faces])
    everyone = np.arange(len(faces))
    return [
        (everyone[recordings != r].astype(np.int64), everyone[recordings == r].astype(np.int64))
        for r in sorted(set(recordings.tolist()))
    ]
