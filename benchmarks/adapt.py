"""Teaching the reader a site: accuracy against the number of labelled faces, picked or at random.

    python scripts/make_anchors.py --heldout          # once: the held-out twin's anchors
    nice -n 10 python -m benchmarks.adapt             # the tables; --grid: the l2/site_weight grid
    nice -n 10 python -m benchmarks.adapt --time-only # time and peak memory of one adaptation

The site (benchmarks/adapt_site.py): the people held out of the fine-tuning (faces-dev and
faces-extra), each photo seen under the site's warm dim light, noise, a 24-120 px face and JPEG;
each person is put in one of four "recordings". The parent is the default ensemble's held-out twin
(it never saw these people). For each of ``--splits`` splits, half the site's people are the pool
staff label from and the other half are scored (never used for fitting): the parent alone, and
adapters fitted on 25, 50, 100 and 200 labels picked as the label page picks them
(app/training/pick.py) or at random (``--repeats`` draws). "adapted" is the adapter always applied;
"as decided" applies it only when adapt() says it won (what the product registers); "anchors
only": the bias fitted on the anchors alone, no site label; "shuffled": the random draws with their
labels shuffled among them (the adapter must not win on them). The same with the photos as they
are ("plain"), where there is no site to learn. Readings are cached in --cache.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import resource
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import numpy.typing as npt

from app.pipeline.classify.adapter import adapted_probs
from app.training.adapt import AdaptConfig, AdaptError, Anchors, SiteFace, adapt, load_anchors
from app.training.pick import SIZE_BINS, FaceRow, pick
from app.training.site_fit import FitData, balanced, fit, fit_data, label_mask, readings, row_weights
from benchmarks.adapt_site import Photo, cached_readings, cached_walk_readings, photos, site_height, walk_faces
from benchmarks.shared import HELDOUT_DEFAULT, use_heldout_models

OUT = Path(__file__).resolve().parent / "out"
CACHE = Path("/work/cache-adapt")
LABEL_COUNTS = (25, 50, 100, 200)
RECORDINGS = 4


@dataclass(frozen=True)
class Site:
    photos: list[Photo]
    rows: list[int]  # indices into photos
    logp: npt.NDArray[np.float32]  # (len(rows), 7)
    person: npt.NDArray[np.int64]
    recording: npt.NDArray[np.int64]
    height: npt.NDArray[np.float64]
    labels: list[str]
    identity: list[str]  # who each face shows: the split keeps an identity on one side
    frame: npt.NDArray[np.int64]  # the face's frame in its recording (photos: its row)
    time_s: npt.NDArray[np.float64]


def _hash01(text: str) -> float:
    return int(hashlib.sha1(text.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF


def make_site(all_photos: list[Photo], condition: str, cache: Path) -> Site:
    rows = [i for i, p in enumerate(all_photos) if p.held_out]
    logp = cached_readings(HELDOUT_DEFAULT, condition, all_photos, rows, cache, print)
    ok = np.isfinite(logp).all(axis=1)
    rows, logp = [r for r, k in zip(rows, ok, strict=True) if k], logp[ok]
    names = [all_photos[r].person for r in rows]
    ids = {n: i for i, n in enumerate(dict.fromkeys(names))}
    person = np.asarray([ids[n] for n in names], dtype=np.int64)
    recording = np.asarray([int(_hash01(f"rec:{n}") * RECORDINGS) for n in names], dtype=np.int64)
    height = np.asarray([site_height(r) for r in rows]) if condition == "site" else np.full(len(rows), 150.0)
    index = np.arange(len(rows), dtype=np.int64)
    labels = [all_photos[r].label for r in rows]
    return Site(all_photos, rows, logp, person, recording, height, labels, names, index, index.astype(np.float64))


def make_walk_site(n_videos: int, cache: Path) -> Site:
    """The faces of ``n_videos`` walkthroughs of held-out people (every 3rd frame), one recording each."""
    faces, videos = walk_faces(n_videos, cache / "walks")
    logp = cached_walk_readings(HELDOUT_DEFAULT, faces, videos, cache, print)
    ok = np.isfinite(logp).all(axis=1)
    faces, logp = [f for f, k in zip(faces, ok, strict=True) if k], logp[ok]
    tracks = {t: i for i, t in enumerate(dict.fromkeys((f.video, f.track) for f in faces))}
    return Site(
        [],
        [],
        logp,
        np.asarray([tracks[(f.video, f.track)] for f in faces], dtype=np.int64),
        np.asarray([f.video for f in faces], dtype=np.int64),
        np.asarray([float(f.box[3]) for f in faces]),
        [f.label for f in faces],
        [f.identity for f in faces],
        np.asarray([f.frame for f in faces], dtype=np.int64),
        np.asarray([f.time_s for f in faces]),
    )


def split_people(site: Site, split: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(pool, test) row indices: half the people each."""
    in_pool = np.asarray([_hash01(f"{split}:{n}") < 0.5 for n in site.identity])
    idx = np.arange(len(site.labels), dtype=np.int64)
    return idx[in_pool], idx[~in_pool]


def picked(site: Site, pool: npt.NDArray[np.int64], n: int) -> npt.NDArray[np.int64]:
    """``n`` faces of the pool as the label page picks them (one a person-second...)."""
    row_of = {(int(site.recording[i]), int(site.frame[i]), int(site.person[i])): int(i) for i in pool}
    rows = [
        FaceRow(
            int(site.recording[i]),
            int(site.frame[i]),
            float(site.time_s[i]),
            (0, 0, int(site.height[i]), int(site.height[i])),
            int(site.person[i]),
            None,
            tuple(np.exp(site.logp[i]).tolist()),
        )
        for i in pool
    ]
    chosen = pick(rows, limit=n, fps=None)
    return np.asarray([row_of[(c.recording_id, c.frame, c.person or 0)] for c in chosen], dtype=np.int64)


def site_faces(site: Site, rows: npt.NDArray[np.int64], *, shuffle: int | None = None) -> list[SiteFace]:
    """The site's faces ``rows`` with their true labels, or (``shuffle``: a seed) the same labels shuffled."""
    labels = [site.labels[i] for i in rows]
    if shuffle is not None:
        labels = [labels[k] for k in np.random.default_rng(shuffle).permutation(len(labels))]
    return [
        SiteFace(
            int(site.recording[i]),
            int(site.person[i]),
            int(i),
            (0, 0, int(site.height[i]), int(site.height[i])),
            label,
            site.logp[i],
        )
        for i, label in zip(rows, labels, strict=True)
    ]


def score(probs: np.ndarray, labels: Sequence[str]) -> dict[str, float]:
    r = readings(probs, labels)
    return {
        "balanced": balanced(r.valence_true, r.valence_right),
        "valence": float(r.valence_right.mean()),
        "emotion": float(r.emotion_right.mean()),
    }


def by_size(probs: np.ndarray, labels: Sequence[str], height: np.ndarray) -> dict[str, float]:
    edges = (0, *SIZE_BINS, 10_000)
    out = {}
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        keep = (height >= lo) & (height < hi)
        if keep.sum() >= 20:
            out[f"{lo}-{hi}px" if hi < 10_000 else f">={lo}px"] = score(
                probs[keep], [labels[i] for i in np.flatnonzero(keep)]
            )["balanced"]
    return out


def run_curve(
    site: Site, anchors: Anchors | None, config: AdaptConfig, splits: int, repeats: int
) -> list[dict[str, object]]:
    """One row per (split, way of picking, n, draw): test scores of parent, adapted, as decided."""
    identity = (np.eye(7), np.zeros(7))
    rows: list[dict[str, object]] = []
    for split in range(splits):
        pool, test = split_people(site, split)
        test_labels = [site.labels[i] for i in test]
        parent = adapted_probs(*identity, site.logp[test])
        if anchors is not None:  # the bias the anchors alone give, without a single site label
            masks = np.eye(7)[anchors.label]
            W, b = fit(
                FitData(anchors.logp.astype(np.float64), masks, row_weights(masks, balance=config.balance)),
                l2=config.l2,
                bias_only=True,
            )
            alone = adapted_probs(W, b, site.logp[test])
            rows.append(
                {
                    "split": split,
                    "way": "anchors only",
                    "n": 0,
                    **score(alone, test_labels),
                    "by_size": by_size(alone, test_labels, site.height[test]),
                }
            )
        rows.append(
            {
                "split": split,
                "way": "parent",
                "n": 0,
                **score(parent, test_labels),
                "by_size": by_size(parent, test_labels, site.height[test]),
            }
        )
        for n in LABEL_COUNTS:
            draws = [("picked", picked(site, pool, n))] + [
                ("random", np.random.default_rng(1000 * split + r).choice(pool, n, replace=False))
                for r in range(repeats)
            ]
            draws += [("shuffled", chosen) for way, chosen in draws if way == "random"]
            for k, (way, chosen) in enumerate(draws):
                try:
                    result = adapt(site_faces(site, chosen, shuffle=k if way == "shuffled" else None), anchors, config)
                except AdaptError as exc:
                    rows.append({"split": split, "way": way, "n": n, "error": str(exc)})
                    continue
                probs = adapted_probs(result.W, result.b, site.logp[test])
                decided = probs if result.won else parent
                rows.append(
                    {
                        "split": split,
                        "way": way,
                        "n": n,
                        **score(probs, test_labels),
                        "decided": score(decided, test_labels)["balanced"],
                        "won": result.won,
                        "cv_gain": result.gain,
                        "p_no_gain": result.p_no_gain,
                        "by_recording_ok": result.by_recording is None
                        or result.by_recording[1].balanced_valence >= result.by_recording[0].balanced_valence,
                        "by_size": by_size(probs, test_labels, site.height[test]),
                    }
                )
            print(f"  split {split}, {n} labels done", flush=True)
    return rows


def run_grid(site: Site, anchors: Anchors | None, splits: int) -> dict[str, dict[int, float]]:
    """Test balanced valence accuracy of the adapter fitted on picked labels (always applied), per
    l2, site_weight and variant (bias only, no anchors, labels not balanced by valence)."""
    configs = [(f"l2={l2:g} w={w:g}", l2, w, "") for l2 in (1e-3, 1e-2, 1e-1) for w in (0.1, 0.3, 1.0)]
    configs += [(f"bias only, l2={l2:g} w={w:g}", l2, w, "bias") for l2 in (1e-3, 1e-2, 1e-1) for w in (0.3, 1.0)]
    configs += [
        ("bias only, no anchors, l2=0.01", 1e-2, 1.0, "no anchors"),
        ("bias only, not balanced, l2=0.01 w=0.3", 1e-2, 0.3, "raw"),
    ]
    out: dict[str, dict[int, float]] = {name: {} for name, *_ in configs}
    anchor_z = anchors.logp.astype(np.float64) if anchors is not None else None
    anchor_m = np.eye(7)[anchors.label] if anchors is not None else None
    for n in LABEL_COUNTS:
        values: dict[str, list[float]] = {name: [] for name, *_ in configs}
        for split in range(splits):
            pool, test = split_people(site, split)
            chosen = picked(site, pool, n)
            z = site.logp[chosen].astype(np.float64)
            masks = np.stack([label_mask(site.labels[i]) for i in chosen])
            for name, l2, w, variant in configs:
                no_anchors = variant == "no anchors"
                data = fit_data(
                    z,
                    masks,
                    None if no_anchors else anchor_z,
                    None if no_anchors else anchor_m,
                    w,
                    balance=variant != "raw",
                )
                W, b = fit(data, l2=l2, bias_only=variant != "")
                values[name].append(
                    score(adapted_probs(W, b, site.logp[test]), [site.labels[i] for i in test])["balanced"]
                )
        for name in values:
            out[name][n] = float(np.mean(values[name]))
        print(f"  grid: {n} labels done", flush=True)
    return out


def time_one(cache: Path) -> dict[str, float]:
    """One adaptation with 200 picked labels, reading the crops with the parent first (run in a
    fresh process, so that the peak memory is this job's)."""
    from app.pipeline.classify import make_classifier
    from app.training.anchors import read_crops
    from benchmarks.adapt_site import cached_boxes, crop_reader

    all_photos = photos()
    site = make_site(all_photos, "site", cache)
    pool, _ = split_people(site, 0)
    chosen = picked(site, pool, 200)
    boxes = cached_boxes(all_photos, cache, print)
    t0, c0 = time.perf_counter(), time.process_time()
    classifier = make_classifier(HELDOUT_DEFAULT)
    logp = read_crops(classifier, crop_reader(all_photos, boxes, "site", [site.rows[i] for i in chosen]), len(chosen))
    t_read = time.perf_counter() - t0
    faces = [replace(f, logp=z) for f, z in zip(site_faces(site, chosen), logp, strict=True)]
    result = adapt(faces, load_anchors(HELDOUT_DEFAULT))
    return {
        "labels": len(faces),
        "wall_s": round(time.perf_counter() - t0, 2),
        "read_s": round(t_read, 2),
        "adapt_s": round(time.perf_counter() - t0 - t_read, 2),
        "cpu_s": round(time.process_time() - c0, 2),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "won": result.won,
    }


def summarise(rows: list[dict[str, object]]) -> list[str]:
    """Markdown: mean over splits (and random draws) for each way and n."""
    lines = [
        "| labels | way | balanced valence | valence | 7-class | as decided | adapter won |",
        "|---:|---|---:|---:|---:|---:|---:|",
    ]
    for n in (0, *LABEL_COUNTS):
        for way in ("parent", "anchors only") if n == 0 else ("picked", "random", "shuffled"):
            got = [r for r in rows if r["n"] == n and r["way"] == way and "error" not in r]
            if not got:
                continue
            mean = {k: float(np.mean([float(r[k]) for r in got])) for k in ("balanced", "valence", "emotion")}
            decided = f"{np.mean([float(r['decided']) for r in got]):.1%}" if n else ""
            won = f"{sum(bool(r['won']) for r in got)}/{len(got)}" if n else ""
            cells = [f"{mean[k]:.1%}" for k in ("balanced", "valence", "emotion")]
            lines.append(f"| {n or '-'} | {way} | " + " | ".join([*cells, decided, won]) + " |")
    return lines


def registered(rows: list[dict[str, object]], thresholds: Sequence[float] = (0.10, 0.05, 0.01)) -> list[str]:
    """How often the adapter would be registered, with true labels and with shuffled ones, were the
    bootstrap's bar (``max_p_no_gain``) each of ``thresholds``: the false wins a bar lets through."""
    lines = ["| max_p_no_gain | true labels registered | shuffled labels registered |", "|---:|---:|---:|"]
    for t in thresholds:
        cells = []
        for shuffled in (False, True):
            got = [r for r in rows if r["n"] and "error" not in r and (r["way"] == "shuffled") == shuffled]
            wins = sum(
                float(r["cv_gain"]) > 0 and float(r["p_no_gain"]) < t and bool(r["by_recording_ok"])  # type: ignore[arg-type]
                for r in got
            )
            cells.append(f"{wins}/{len(got)}")
        lines.append(f"| {t:g} | " + " | ".join(cells) + " |")
    return lines


def size_table(rows: list[dict[str, object]]) -> list[str]:
    bins = sorted(
        {b for r in rows for b in r.get("by_size", {})}, key=lambda s: int(s.strip(">=").split("-")[0].rstrip("px"))
    )  # type: ignore[union-attr]
    lines = ["| labels | way | " + " | ".join(bins) + " |", "|---:|---|" + "---:|" * len(bins)]
    for n, way in ((0, "parent"), (0, "anchors only"), *((n, w) for n in LABEL_COUNTS for w in ("picked", "random"))):
        got = [r for r in rows if r["n"] == n and r["way"] == way and "by_size" in r]
        if got:
            cells = [f"{np.mean([r['by_size'][b] for r in got if b in r['by_size']]):.1%}" for b in bins]  # type: ignore[index]
            lines.append(f"| {n or '-'} | {way} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--splits", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3, help="random draws of labels per split and count")
    parser.add_argument("--grid", action="store_true", help="also the l2 / site_weight / bias-only grid")
    parser.add_argument("--conditions", nargs="+", default=["site", "plain"], help="site, plain, walks")
    parser.add_argument("--walks", type=int, default=16, help="walkthrough videos of the 'walks' condition")
    parser.add_argument("--time-only", action="store_true")
    parser.add_argument("--cache", type=Path, default=CACHE if CACHE.is_dir() else OUT / "adapt-cache")
    parser.add_argument("--time-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    use_heldout_models()
    if args.time_child:
        print(json.dumps(time_one(args.cache)))
        return
    timing = json.loads(
        subprocess.run(
            [sys.executable, "-m", "benchmarks.adapt", "--time-child", "--cache", str(args.cache)],
            check=True,
            capture_output=True,
            text=True,
        )
        .stdout.strip()
        .splitlines()[-1]
    )
    print("one adaptation with 200 labels:", timing)
    report: dict[str, object] = {"date": datetime.now(UTC).isoformat(timespec="minutes"), "timing": timing}
    if not args.time_only:
        anchors = load_anchors(HELDOUT_DEFAULT)
        if anchors is None:
            raise SystemExit("no anchors for the held-out twin: run python scripts/make_anchors.py --heldout first")
        all_photos = photos()
        for condition in args.conditions:
            site = (
                make_walk_site(args.walks, args.cache)
                if condition == "walks"
                else make_site(all_photos, condition, args.cache)
            )
            print(
                f"{condition}: {len(site.labels)} faces of {len(set(site.person.tolist()))} people; "
                f"{len(anchors)} anchors",
                flush=True,
            )
            rows = run_curve(site, anchors, AdaptConfig(), args.splits, args.repeats)
            report[condition] = rows
            print("\n".join(summarise(rows)))
            print("\n".join(size_table(rows)))
            print("\n".join(registered(rows)))
            if args.grid and condition == "site":
                grid = run_grid(site, anchors, args.splits)
                report["grid"] = grid
                print("| config | " + " | ".join(str(n) for n in LABEL_COUNTS) + " |")
                for name, cells in grid.items():
                    print(f"| {name} | " + " | ".join(f"{cells[n]:.1%}" for n in LABEL_COUNTS) + " |")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "adapt.json").write_text(json.dumps(report, indent=1, default=str) + "\n")
    print(f"wrote {OUT / 'adapt.json'}")


if __name__ == "__main__":
    main()
