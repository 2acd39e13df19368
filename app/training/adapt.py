"""Teach the reader a site: a small adapter on the parent model's output, fitted on faces that the
site's staff labelled, kept only when it reads the site's people better than the parent does.

The parent model (by default the default method's, ``faceapi-ft+minixception-ft+facerec-ft``)
reads each face as it always does; the adapter maps the parent's 7 log-probabilities ``z`` to
``softmax(W z + b)`` (W starts at the identity, b at zero, so the untrained adapter *is* the
parent). It is fitted with an L2 pull towards (I, 0) on the site's labelled faces together with
*anchors*: the parent's readings of its own base training photos with their true labels
(``app/assets/models/anchors-<parent>.npz``), so that the adapter learns what is particular to
the site without forgetting the rest.

Scoring is cross-validated by (recording, person): a person is never in the fold that fits and the
fold that scores. The headline is the balanced valence accuracy (mean recall over the valences the
labels contain). The adapter has *won* when its gain over the parent on the same folds is positive
and a paired bootstrap over people finds it no better in fewer than ``max_p_no_gain`` of resamples.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from app.pipeline.assets import ASSETS
from app.pipeline.classify.adapter import adapted_probs as apply
from app.pipeline.models import models_dir
from app.pipeline.types import EMOTIONS, VALENCES
from app.training.site_fit import (
    LABELS,
    FitData,
    Floats,
    balanced,
    bootstrap_gain,
    fit,
    fit_data,
    label_mask,
    label_valence,
    readings,
)
from app.training.site_folds import Folds, group_folds, group_keys, recording_folds

__all__ = [
    "LABELS",
    "AdaptConfig",
    "AdaptError",
    "AdaptResult",
    "AdaptStopped",
    "Anchors",
    "Score",
    "SiteFace",
    "adapt",
    "anchors_path",
    "group_folds",
    "load_anchors",
    "recording_folds",
]


class AdaptError(Exception):
    """The labels cannot make an adapter (too few, one valence only...); the message says what to label."""


class AdaptStopped(Exception):
    """``stop()`` turned true between two steps: nothing was fitted to the end (the caller re-queues)."""


@dataclass(frozen=True)
class SiteFace:
    """One labelled face of the site, with the parent's reading of its crop."""

    recording_id: int
    person: int | None  # person (track) id within the recording; None = its own group
    frame: int
    box: tuple[int, int, int, int]  # x, y, w, h in frame pixels
    label: str  # one of EMOTIONS or the valences (positive, neutral, negative)
    logp: npt.NDArray[np.float32]  # (7,) the parent's log-probabilities on this crop


@dataclass(frozen=True)
class Anchors:
    """The parent's readings of base training photos and their true labels (EMOTIONS indices)."""

    parent: str
    logp: npt.NDArray[np.float32]  # (n, 7)
    label: npt.NDArray[np.int64]  # (n,)

    def __len__(self) -> int:
        return len(self.label)


@dataclass(frozen=True)
class AdaptConfig:
    """How an adapter is fitted and judged (defaults chosen by ``python -m benchmarks.adapt``)."""

    #: cross-validation folds (grouped by recording and person)
    folds: int = 5
    #: pull of W towards the identity and of b towards 0
    l2: float = 0.01
    #: the site's faces count this much in total against the anchors' 1
    site_weight: float = 0.3
    #: each valence's labels (site's and anchors' apart) weigh the same in the fit
    balance: bool = True
    #: below this many labels only the bias b is fitted (W stays the identity); 0: always W and b.
    #: On the benchmark's site b alone did better than W and b at every count measured (25-200)
    bias_only_below: int = 500
    #: paired bootstrap resamples of the people
    bootstrap: int = 1000
    #: the adapter wins only if it is no better than the parent in fewer than this share of resamples.
    #: At 0.10 shuffled labels were registered in 6 of 108 benchmark runs (5 of 36 on walkthroughs,
    #: whose face tracks are not independent people): docs/benchmarks/adapt.md
    max_p_no_gain: float = 0.05
    #: with labels from 3 recordings or more, it must also be no worse leaving one recording out at a time
    check_by_recording: bool = True
    #: the least labels, the least people, and the least labels of each of two valences to adapt at all
    min_labels: int = 20
    min_people: int = 5
    min_per_valence: int = 5
    seed: int = 0


@dataclass(frozen=True)
class Score:
    """One model's cross-validated score on the site's labels."""

    balanced_valence: float  # mean recall over the valences present (the headline)
    valence: float
    emotion: float | None  # 7-class accuracy on the faces labelled with an emotion (None: none were)
    n: int


@dataclass(frozen=True)
class AdaptResult:
    parent: Score
    adapted: Score
    gain: float  # adapted - parent balanced valence accuracy, on the same folds
    p_no_gain: float  # share of bootstrap resamples in which the adapter is no better
    won: bool
    by_recording: tuple[Score, Score] | None  # (parent, adapted) leaving one recording out (>= 3 recordings)
    n_labels: int
    n_people: int
    n_recordings: int
    counts: dict[str, int]
    W: npt.NDArray[np.float32]  # fitted on all the site's faces
    b: npt.NDArray[np.float32]
    reason: str  # one sentence for the user: why it won or not

    def figures(self) -> dict[str, object]:
        """The result as JSON-ready numbers (the registry's sidecar, the API), without W and b."""

        def score(s: Score) -> dict[str, object]:
            return {
                "balanced_valence": round(s.balanced_valence, 4),
                "valence": round(s.valence, 4),
                "emotion": None if s.emotion is None else round(s.emotion, 4),
                "n": s.n,
            }

        return {
            "parent": score(self.parent),
            "adapted": score(self.adapted),
            "gain": round(self.gain, 4),
            "p_no_gain": round(self.p_no_gain, 4),
            "won": self.won,
            "by_recording": None if self.by_recording is None else [score(s) for s in self.by_recording],
            "labels": self.n_labels,
            "people": self.n_people,
            "recordings": self.n_recordings,
            "counts": dict(self.counts),
            "reason": self.reason,
        }


def anchors_path(parent: str, folder: Path | None = None) -> Path:
    """``anchors-<parent>.npz`` (``+`` and other non-name characters become ``_``) in ``folder``,
    default the shipped models' folder."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", parent)
    return (folder or ASSETS / "models") / f"anchors-{stem}.npz"


def load_anchors(parent: str) -> Anchors | None:
    """The parent's anchors: beside the registered models first, then shipped; None when it has none
    (it then adapts on the site's faces alone)."""
    for path in (anchors_path(parent, models_dir()), anchors_path(parent)):
        if path.is_file():
            with np.load(path, allow_pickle=False) as doc:
                return Anchors(
                    str(doc["parent"]) if "parent" in doc else parent,
                    doc["logp"].astype(np.float32),
                    doc["label"].astype(np.int64),
                )
    return None


def check_labels(faces: Sequence[SiteFace], config: AdaptConfig) -> None:
    """Raise AdaptError, saying what to label, when the labels cannot make or judge an adapter."""
    unknown = sorted({f.label for f in faces} - set(LABELS))
    if unknown:
        raise AdaptError(f"labels {', '.join(map(repr, unknown))} are not among {', '.join(LABELS)}")
    n = len(faces)
    if n < config.min_labels:
        raise AdaptError(
            f"adapting needs at least {config.min_labels} labelled faces and this site has {n}: "
            f"label {config.min_labels - n} more"
        )
    people = len(set(group_keys(faces)))
    if people < config.min_people:
        raise AdaptError(
            f"adapting needs the faces of at least {config.min_people} different people (a model is "
            f"scored on people it did not learn from) and the labels show {people}: label other people's faces"
        )
    per_valence = Counter(VALENCES[label_valence(f.label)].value for f in faces)
    enough = [v.value for v in VALENCES if per_valence[v.value] >= config.min_per_valence]
    if len(enough) < 2:
        have = ", ".join(f"{v.value} {per_valence[v.value]}" for v in VALENCES)
        missing = [v.value for v in VALENCES if v.value not in enough]
        raise AdaptError(
            f"adapting needs at least {config.min_per_valence} labelled faces of each of two valences "
            f"(has {have}): label more faces that look {' or '.join(missing)}"
        )


def _score(probs: Floats, labels: Sequence[str]) -> tuple[Score, npt.NDArray[np.bool_]]:
    r = readings(probs, labels)
    emotion = float(r.emotion_right[r.emotion_labelled].mean()) if r.emotion_labelled.any() else None
    score = Score(balanced(r.valence_true, r.valence_right), float(r.valence_right.mean()), emotion, len(labels))
    return score, r.valence_right


class _Fitter:
    """Fits W, b on a subset of the site's faces (with all the anchors)."""

    def __init__(self, faces: Sequence[SiteFace], anchors: Anchors | None, config: AdaptConfig) -> None:
        self.z = np.stack([np.asarray(f.logp, dtype=np.float64) for f in faces])
        self.masks = np.stack([label_mask(f.label) for f in faces])
        self.config = config
        if anchors is not None and len(anchors):
            self.anchor_z: Floats | None = anchors.logp.astype(np.float64)
            self.anchor_masks: Floats | None = np.eye(len(EMOTIONS))[anchors.label]
        else:
            self.anchor_z = self.anchor_masks = None

    def fit(self, rows: npt.NDArray[np.int64]) -> tuple[Floats, Floats]:
        data: FitData = fit_data(
            self.z[rows],
            self.masks[rows],
            self.anchor_z,
            self.anchor_masks,
            self.config.site_weight,
            balance=self.config.balance,
        )
        bias_only = len(rows) < self.config.bias_only_below
        return fit(data, l2=self.config.l2, bias_only=bias_only)

    def cross_validate(self, folds: Folds, step: Callable[[], None]) -> Floats:
        """Out-of-fold probabilities of the adapter for every face."""
        out = np.zeros_like(self.z)
        for train, test in folds:
            W, b = self.fit(train)
            out[test] = apply(W, b, self.z[test])
            step()
        return out


def adapt(
    faces: Sequence[SiteFace],
    anchors: Anchors | None,
    config: AdaptConfig = AdaptConfig(),
    progress: Callable[[float, str], None] | None = None,
    stop: Callable[[], bool] | None = None,
) -> AdaptResult:
    """Fit and judge a site adapter. Raises AdaptError (too few labels: the message says how many
    more of what) and AdaptStopped (``stop()`` turned true between two steps)."""
    check_labels(faces, config)
    labels = [f.label for f in faces]
    fitter = _Fitter(faces, anchors, config)
    folds = group_folds(faces, config.folds, config.seed)
    recordings = sorted({f.recording_id for f in faces})
    by_rec = recording_folds(faces) if len(recordings) >= 3 else []
    total = len(folds) + len(by_rec) + 2
    done = [0]

    def step(message: str = "") -> None:
        if stop is not None and stop():
            raise AdaptStopped("stopped")
        done[0] += 1
        if progress is not None:
            progress(min(done[0] / total, 1.0), message)

    if progress is not None:
        progress(0.0, f"{len(faces)} labels of {len(set(group_keys(faces)))} people, {len(folds)} folds by person")
    parent_probs = apply(np.eye(len(EMOTIONS)), np.zeros(len(EMOTIONS)), fitter.z)
    adapted_probs = fitter.cross_validate(folds, lambda: step("fitted and scored a fold"))
    parent, parent_right = _score(parent_probs, labels)
    adapted, adapted_right = _score(adapted_probs, labels)
    by_recording = None
    if by_rec:
        rec_probs = fitter.cross_validate(by_rec, lambda: step("fitted and scored leaving one recording out"))
        by_recording = (parent, _score(rec_probs, labels)[0])
    keys = group_keys(faces)
    index = {key: i for i, key in enumerate(dict.fromkeys(keys))}
    groups = np.asarray([index[key] for key in keys], dtype=np.int64)
    gains = bootstrap_gain(
        groups,
        readings(parent_probs, labels).valence_true,
        parent_right,
        adapted_right,
        rounds=config.bootstrap,
        seed=config.seed,
    )
    gain = adapted.balanced_valence - parent.balanced_valence
    p_no_gain = float((gains <= 0).mean())
    loses_by_recording = (
        config.check_by_recording
        and by_recording is not None
        and by_recording[1].balanced_valence < by_recording[0].balanced_valence
    )
    by_person = gain > 0 and p_no_gain < config.max_p_no_gain
    won = by_person and not loses_by_recording
    step("compared the two by bootstrap over people")
    W, b = fitter.fit(np.arange(len(faces), dtype=np.int64))
    step("fitted the adapter on all the labels")
    people = len(set(group_keys(faces)))
    return AdaptResult(
        parent=parent,
        adapted=adapted,
        gain=gain,
        p_no_gain=p_no_gain,
        won=won,
        by_recording=by_recording,
        n_labels=len(faces),
        n_people=people,
        n_recordings=len(recordings),
        counts=dict(sorted(Counter(labels).items())),
        W=W.astype(np.float32),
        b=b.astype(np.float32),
        reason=explain(
            parent,
            adapted,
            gain,
            p_no_gain,
            won,
            people,
            config,
            by_recording if by_person and loses_by_recording else None,
        ),
    )


def explain(
    parent: Score,
    adapted: Score,
    gain: float,
    p_no_gain: float,
    won: bool,
    people: int,
    config: AdaptConfig,
    lost_by_recording: tuple[Score, Score] | None = None,
) -> str:
    """The decision in one sentence a user reads."""
    scores = (
        f"{adapted.balanced_valence:.0%} of valences right (balanced over the valences) against the parent "
        f"model's {parent.balanced_valence:.0%}, on {adapted.n} labelled faces of {people} people, each scored "
        "by a model that never saw that person"
    )
    if lost_by_recording is not None:
        by_parent, by_adapted = lost_by_recording
        return (
            f"The adapted model scored better person by person ({scores}) but worse when each recording was "
            f"left out in turn ({by_adapted.balanced_valence:.0%} against {by_parent.balanced_valence:.0%}): it "
            "learnt these recordings rather than the site; nothing was registered: label faces of more recordings."
        )
    if won:
        return f"The adapted model reads this site better: {scores} (chance that it is no better: {p_no_gain:.0%})."
    if gain <= 0:
        return f"The adapted model is no better than the parent model: {scores}; nothing was registered."
    return (
        f"The adapted model looks slightly better ({scores}) but it could be luck: it is no better in "
        f"{p_no_gain:.0%} of resamples of the people (it must be under {config.max_p_no_gain:.0%}); nothing was "
        "registered: label more faces, of more people, and adapt again."
    )
