"""Expression changes and the smoother: where a track is cut, how often it is cut where nothing
changed (the false-alarm rate, set on held-out people), and what smoothing does to the faces that
change.

    nice -n 5 python -m benchmarks.changes                       # 15 fps, penalties 0..16
    python -m benchmarks.changes --fps 15 30 --penalties 4 8 12

The walkthroughs are benchmarks/accuracy.py's (benchmarks/synth.py): in each group one person
changes expression mid-approach (to another photo: of the same person where faces-dev has one,
else of someone else standing in the same place, so a track can also change person there). The
held-out people are split in two halves by person, as benchmarks/calibration.py splits them.

1. Each walkthrough is analysed once with the default's held-out twin, without the two-sided pass
   (the readings each track collected), and once without smoothing (``smooth_tau_s`` 0: every face
   read on every frame, no smoothing).
2. For each ``--penalties`` value (the appearance check off) the two-sided pass runs over the same readings
   (app.pipeline.run.smooth_recording with ``smooth_change_penalty``) and is scored:
   - **false cuts per track-minute**: cuts of the change test (app.pipeline.smooth.ChangeModel) on a
     track further than ``--window-s`` from any change of the person the track follows (its
     majority person), per minute of track;
   - **changes cut**: true changes inside a track with a cut within ``--window-s``;
   - per-frame and per-face valence right (a missed face is wrong), and per-face **at changes**:
     the faces of the people who change, from their change to ``--after-s`` later;
   - beside them the same figures without smoothing.
3. The same with the appearance check (app/pipeline/appearance.py) at each
   ``--identity-thresholds`` value, at the default penalty: **false person cuts** (further than
   ``--window-s`` from a change of the true person the track's faces show) and person changes cut.
4. The penalty is the smallest whose false cuts on half A's tracks (all ``--fps`` together: one
   penalty serves every rate) stay at or under ``--max-false-per-min``; half B and the standard
   walkthroughs (all held-out people) measure it; the identity threshold likewise the smallest
   whose false person cuts stay within the same rate.
"""

from __future__ import annotations

import argparse
import itertools
import json
import pickle
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from app.pipeline.analyzer import FrameAnalyzer, valence_changes
from app.pipeline.appearance import AppearanceLog
from app.pipeline.classify.ensemble import JOIN
from app.pipeline.config import PipelineConfig
from app.pipeline.models import resolve_model
from app.pipeline.run import analyze, iter_results, smooth_recording, summarise
from app.pipeline.sources import open_source
from app.pipeline.store import FrameStore
from app.pipeline.types import VALENCE_OF, FrameResult, Image, SourceInfo
from benchmarks.accuracy import DEFAULT_FACES, OUT, Engines, WalkScore, held_out, match, walkthroughs
from benchmarks.calibration import halves
from benchmarks.shared import HELDOUT_DEFAULT, use_heldout_models
from benchmarks.synth import Walkthrough, load_people


class _NoDescriber:
    """For readings read back from the cache: their descriptors are all taken already."""

    def describe(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        raise AssertionError("cached readings describe nothing")


NO_DESCRIBER = _NoDescriber()


@dataclass
class Raw:
    """One walkthrough's readings before the two-sided pass (with the descriptors sampled along
    each track), and its analysis without smoothing."""

    info: SourceInfo
    readings: list[FrameResult]
    appearance: AppearanceLog | None
    unsmoothed: list[FrameResult]
    walk: Walkthrough


@dataclass
class CutScore:
    false_cuts: int = 0
    track_minutes: float = 0.0
    changes_cut: int = 0
    changes_in_tracks: int = 0

    def add(self, other: CutScore) -> None:
        self.false_cuts += other.false_cuts
        self.track_minutes += other.track_minutes
        self.changes_cut += other.changes_cut
        self.changes_in_tracks += other.changes_in_tracks

    @property
    def false_per_min(self) -> float:
        return self.false_cuts / self.track_minutes if self.track_minutes else 0.0


@dataclass
class AtChanges:
    """Faces of the people who change, from the change to ``after_s`` later: right / seen."""

    right: int = 0
    seen: int = 0
    by_run: dict[str, tuple[int, int]] = field(default_factory=dict)

    @property
    def share(self) -> float | None:
        return self.right / self.seen if self.seen else None


def readings_of(walks: Sequence[Walkthrough], config: PipelineConfig, engines: Engines) -> list[Raw]:
    """Step 1: each walkthrough's track readings (the analyzer in two-sided mode, before the pass)
    and its analysis with smoothing off; kept beside the video (``.changes.pkl``, remade when the
    video or the model is newer) so another sweep of the pass reuses them."""
    plain = replace(config, smooth_tau_s=0.0)
    out = []
    for w in walks:
        cache = w.path.with_suffix(".changes.pkl")
        model = resolve_model(config.model.split(JOIN)[0])
        newest = max(w.path.stat().st_mtime, model.stat().st_mtime if model is not None else 0.0)
        if cache.is_file() and cache.stat().st_mtime > newest:
            kept = pickle.loads(cache.read_bytes())
            if kept["model"] == config.model:
                log = AppearanceLog(kept["policy"], NO_DESCRIBER, samples=kept["samples"]) if kept["policy"] else None
                out.append(Raw(kept["info"], kept["readings"], log, kept["unsmoothed"], w))
                continue
        source = open_source(w.path)
        fps = source.info.fps or config.default_fps
        analyzer = FrameAnalyzer(config, engines.detector(config), engines.classifier(config), fps=fps, two_sided=True)
        readings = list(iter_results(source, analyzer, batch=config.batch_frames))
        unsmoothed = analyze(open_source(w.path), plain, engines.detector(plain), engines.classifier(plain))
        out.append(Raw(source.info, readings, analyzer.appearance, list(unsmoothed.frames), w))
        log = analyzer.appearance
        kept = {
            "model": config.model,
            "info": source.info,
            "readings": readings,
            "unsmoothed": list(unsmoothed.frames),
            "policy": None if log is None else log.policy,
            "samples": None if log is None else dict(log.samples),
        }
        cache.write_bytes(pickle.dumps(kept))
    return out


def cut_score(frames: Sequence[FrameResult], walk: Walkthrough, config: PipelineConfig, window_s: float) -> CutScore:
    """Cuts of ``config``'s change test on each track's readings against the true changes."""
    test = valence_changes(config)
    window = window_s * walk.fps
    tracks: dict[int, list[tuple[int, np.ndarray, float, str | None]]] = defaultdict(list)
    for f, truth in zip(frames, walk.frames, strict=True):
        person_of = {i: p for p, i in match(truth.faces, [x.box for x in f.faces]).items()}
        for i, face in enumerate(f.faces):
            if face.track is None or face.reliability == 0.0:  # 0: no reading on this frame
                continue
            r = 1.0 if face.reliability is None else face.reliability
            weight = max(r, 0.0) ** config.reliability_power
            tracks[face.track].append((f.number, np.append(face.probs, r), weight, person_of.get(i)))
    changes: dict[str, list[int]] = defaultdict(list)
    for c in walk.changes:
        changes[c.person].append(c.frame)
    score = CutScore()
    for rows in tracks.values():
        if len(rows) < 2:
            continue
        numbers = np.array([r[0] for r in rows])
        people = Counter(r[3] for r in rows if r[3] is not None).most_common(1)
        person = people[0][0] if people else None
        true = [c for c in changes.get(person or "", []) if numbers[0] < c <= numbers[-1]]
        score.track_minutes += (numbers[-1] - numbers[0] + 1) / walk.fps / 60
        score.changes_in_tracks += len(true)
        if test is None:
            continue
        readings, weights = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
        found: set[int] = set()
        for cut in numbers[test.cuts(readings, weights)]:
            near = [c for c in true if abs(cut - c) <= window]
            found.update(near)
            score.false_cuts += not near
        score.changes_cut += len(found)
    return score


def person_cut_score(raw: Raw, config: PipelineConfig, window_s: float) -> CutScore:
    """The appearance check's cuts (``config``'s threshold and face size) against where each
    track's true person (the identity of the faces it matched) changes: a cut further than
    ``window_s`` from such a change is false."""
    score = CutScore()
    policy = config.appearance_policy()
    if raw.appearance is None or policy is None:
        return score
    log = replace(raw.appearance, policy=policy)
    who: dict[int, list[tuple[int, str]]] = defaultdict(list)  # track -> (frame, identity) in order
    for f, truth in zip(raw.readings, raw.walk.frames, strict=True):
        faces = {t.person: t for t in truth.faces}
        for person, i in match(truth.faces, [x.box for x in f.faces]).items():
            track = f.faces[i].track
            if track is not None:
                who[track].append((f.number, faces[person].identity))
    window = window_s * raw.walk.fps
    for track, seen in who.items():
        if len(seen) < 2:
            continue
        score.track_minutes += (seen[-1][0] - seen[0][0] + 1) / raw.walk.fps / 60
        true = [n for (n, a), (_, b) in zip(seen[1:], seen[:-1], strict=True) if a != b]
        score.changes_in_tracks += len(true)
        found: set[int] = set()
        for t in log.cut_times(track):
            cut = t * raw.walk.fps + 1  # frame number
            near = [c for c in true if abs(cut - c) <= window]
            found.update(near)
            score.false_cuts += not near
        score.changes_cut += len(found)
    return score


def at_changes(frames: Sequence[FrameResult], walk: Walkthrough, after_s: float) -> tuple[int, int]:
    """(right, seen) valence of the changing people's faces from their change to ``after_s`` later
    (a missed face is wrong)."""
    right = seen = 0
    for c in walk.changes:
        after = VALENCE_OF[c.after]
        for n in range(c.frame, min(len(frames), c.frame + int(after_s * walk.fps)) + 1):
            truth = walk.frames[n - 1]
            faces = {t.person: t for t in truth.faces if t.visible}
            if c.person not in faces:
                continue
            seen += 1
            i = match([faces[c.person]], [x.box for x in frames[n - 1].faces]).get(c.person)
            right += i is not None and frames[n - 1].faces[i].valence is after
    return right, seen


def per_face(s: WalkScore) -> float:
    return sum(s.faces_right_by_bin.values()) / max(1, sum(s.faces_by_bin.values()))


def score_set(
    raws: Sequence[Raw], config: PipelineConfig, args: argparse.Namespace
) -> tuple[dict[str, object], CutScore]:
    """One penalty (``config``) on one set of walkthroughs: its two-sided pass scored, and its cuts."""
    walk_score, cuts, right, seen = WalkScore(), CutScore(), 0, 0
    for raw in raws:
        store = FrameStore()
        for reading in raw.readings:
            store.append(reading)
        policy = config.appearance_policy()
        appearance = None if raw.appearance is None or policy is None else replace(raw.appearance, policy=policy)
        smoothed = list(smooth_recording(store, config, raw.walk.fps, appearance))
        walk_score.add(summarise(raw.info, config, smoothed), raw.walk)
        cuts.add(cut_score(raw.readings, raw.walk, config, args.window_s))
        r, n = at_changes(smoothed, raw.walk, args.after_s)
        right, seen = right + r, seen + n
    return {
        **reading_row(walk_score, right, seen),
        "false_cuts": cuts.false_cuts,
        "track_minutes": round(float(cuts.track_minutes), 2),
        "false_per_min": round(float(cuts.false_per_min), 3),
        "changes_cut": f"{cuts.changes_cut}/{cuts.changes_in_tracks}",
    }, cuts


def reading_row(walk_score: WalkScore, right: int, seen: int) -> dict[str, object]:
    """Per frame, per face, at changes (``right`` of ``seen``), changes shown, scenes right."""
    return {
        "frame": round(walk_score.frames_right / max(1, walk_score.frames), 4),
        "face": round(per_face(walk_score), 4),
        "face_at_changes": round(right / max(1, seen), 4),
        "changes_shown": f"{len(walk_score.change_frames)}/{walk_score.changes}",
        "scenes_right": f"{walk_score.scenes_right}/{walk_score.scenes}",
    }


def unsmoothed_set(raws: Sequence[Raw], config: PipelineConfig, args: argparse.Namespace) -> dict[str, object]:
    plain = replace(config, smooth_tau_s=0.0)
    walk_score, right, seen = WalkScore(), 0, 0
    for raw in raws:
        walk_score.add(summarise(raw.info, plain, raw.unsmoothed), raw.walk)
        r, n = at_changes(raw.unsmoothed, raw.walk, args.after_s)
        right, seen = right + r, seen + n
    return reading_row(walk_score, right, seen)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES, help="faces-dev folder (labels.csv, images/)")
    parser.add_argument("--fps", type=float, nargs="+", default=[15.0], help="frame rates of the walkthroughs")
    parser.add_argument("--fit-videos", type=int, default=5, help="walkthroughs of each half (3 groups each)")
    parser.add_argument("--videos", type=int, default=8, help="standard walkthroughs of all held-out people")
    parser.add_argument(
        "--penalties",
        type=float,
        nargs="+",
        default=[0, 2, 3, 4, 6, 8, 12, 16],
        help="change penalties to try (0: off)",
    )
    parser.add_argument(
        "--identity-thresholds",
        type=float,
        nargs="+",
        default=[0.35, 0.4, 0.45, 0.5, 0.6],
        help="distances between a track's mean descriptors that cut it (app/pipeline/appearance.py)",
    )
    parser.add_argument(
        "--identity-min-px",
        type=float,
        nargs="+",
        default=[32.0, 48.0, 64.0],
        help="faces at least this tall are compared (the readings sample from the default's size up)",
    )
    parser.add_argument("--max-false-per-min", type=float, default=0.5, help="false cuts allowed per track-minute")
    parser.add_argument("--window-s", type=float, default=1.0, help="a cut this close to a true change finds it")
    parser.add_argument("--after-s", type=float, default=3.0, help="'at changes': this long after each change")
    parser.add_argument("--model", default=HELDOUT_DEFAULT, help="emotion model (default: the held-out twin)")
    parser.add_argument("--out", type=Path, default=OUT, help="walkthroughs and changes.json")
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        parser.error(f"{args.faces}: no labels.csv here; give the faces-dev folder with --faces")
    use_heldout_models()
    default = PipelineConfig.for_method("default", model=args.model)
    engines = Engines()
    people = held_out(load_people(args.faces))
    half_a, half_b = halves(people)
    report: dict[str, object] = {"model": default.model, "default_penalty": default.smooth_change_penalty}
    cuts_a: dict[float, list[CutScore]] = defaultdict(list)  # penalty -> half A's cuts at each rate
    person_a: dict[tuple[float, float], list[CutScore]] = defaultdict(list)  # (threshold, min px) -> the same
    for fps in args.fps:
        sets = {
            "half A": walkthroughs(half_a, args.fit_videos, args.out, prefix="calA", fps=fps),
            "half B": walkthroughs(half_b, args.fit_videos, args.out, prefix="calB", fps=fps),
            "standard": walkthroughs(people, args.videos, args.out, fps=fps),
        }
        raws = {name: readings_of(walks, default, engines) for name, walks in sets.items()}
        rows: dict[str, dict[str, object]] = {}
        for name, raw in raws.items():
            rows[f"{name}, no smoothing"] = unsmoothed_set(raw, default, args)
            print(f"{fps:g} fps  {name:9s} no smoothing  {rows[f'{name}, no smoothing']}", flush=True)
            off = replace(default, identity_every_s=0.0)
            for penalty in args.penalties:
                row, cuts = score_set(raw, replace(off, smooth_change_penalty=penalty), args)
                if name == "half A":
                    cuts_a[penalty].append(cuts)
                rows[f"{name}, penalty {penalty:g}"] = row
                print(f"{fps:g} fps  {name:9s} penalty {penalty:4g}  {row}", flush=True)
            for threshold, min_px in itertools.product(args.identity_thresholds, args.identity_min_px):
                checked = replace(default, identity_threshold=threshold, identity_min_px=min_px)
                row, _ = score_set(raw, checked, args)
                split = CutScore()
                for one in raw:
                    split.add(person_cut_score(one, checked, args.window_s))
                row |= {
                    "false_person_cuts": split.false_cuts,
                    "false_person_per_min": round(float(split.false_per_min), 3),
                    "person_changes_cut": f"{split.changes_cut}/{split.changes_in_tracks}",
                }
                if name == "half A":
                    person_a[(threshold, min_px)].append(split)
                key = f"person cut at {threshold:g}, faces from {min_px:g} px"
                rows[f"{name}, penalty {default.smooth_change_penalty:g}, {key}"] = row
                print(f"{fps:g} fps  {name:9s} {key}  {row}", flush=True)
        report[f"{fps:g}"] = {"rows": rows}
    # one penalty for every frame rate: half A's false cuts of all the rates together
    pooled = {}
    for p in args.penalties:
        false_cuts = sum(c.false_cuts for c in cuts_a[p])
        minutes = sum(c.track_minutes for c in cuts_a[p])
        pooled[f"{p:g}"] = round(false_cuts / minutes, 3) if minutes else 0.0
    allowed = [p for p in args.penalties if p > 0 and pooled[f"{p:g}"] <= args.max_false_per_min]
    chosen = min(allowed) if allowed else None
    report["half A false cuts a track-minute, all rates"] = pooled
    report["chosen_penalty"] = chosen
    print(f"half A, false cuts a track-minute at {', '.join(f'{f:g}' for f in args.fps)} fps together: {pooled}")
    print(f"the smallest penalty with at most {args.max_false_per_min} of them: {chosen}")
    person = {}
    for (threshold, min_px), scores in person_a.items():
        minutes = sum(c.track_minutes for c in scores)
        person[f"{threshold:g} from {min_px:g} px"] = (
            round(sum(c.false_cuts for c in scores) / minutes, 3) if minutes else 0.0
        )
    report["half A false person cuts a track-minute, all rates"] = person
    print(f"half A, false person cuts a track-minute (threshold from min px): {person}")
    path = args.out / "changes.json"
    path.write_text(json.dumps(report, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
