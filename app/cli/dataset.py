"""``groupmood dataset``: labelled face folders (the paper's Section 4)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    d = sub.add_parser(
        "dataset",
        help="build labelled face folders (DIR/<label>/*.jpg)",
        description="Dataset tools of the paper's Section 4.",
    )
    dsub = d.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    dx = dsub.add_parser("extract", help="save every face of videos where everyone shows one emotion")
    dx.add_argument("videos", type=Path, nargs="+")
    dx.add_argument("--label", required=True, help="the emotion everybody shows in these videos")
    dx.add_argument("--out", type=Path, required=True)
    dx.add_argument("--min-face", type=int, default=48, help="smallest face side in pixels (default 48)")
    dx.add_argument(
        "--dedup",
        type=float,
        default=6.0,
        help="skip a crop this close (mean grey-level difference) to the track's previous one",
    )
    di = dsub.add_parser("import", help="turn an image,emotion labels file into the folder layout")
    di.add_argument("labels", type=Path)
    di.add_argument("images", type=Path)
    di.add_argument("--out", type=Path, required=True)
    ds = dsub.add_parser("stats", help="counts per class, a sample grid PNG and the train/validation split")
    ds.add_argument("dir", type=Path)
    ds.add_argument("--val-split", type=float, default=0.18)
    d.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from collections import Counter

    from app.training.data import import_labels, read_folder, sample_grid, split
    from app.training.extract import extract_faces

    if args.dataset_command == "extract":
        r = extract_faces(
            args.videos, label=args.label, out=args.out, min_face_px=args.min_face, dedup_threshold=args.dedup
        )
        print(
            f"{r.frames} frames: saved {r.saved} faces to {args.out}; skipped {r.duplicates} near-duplicates and "
            f"{r.too_small} faces under {args.min_face} px"
        )
        return 0
    if args.dataset_command == "import":
        counts, skipped = import_labels(args.labels, args.images, args.out)
        print(
            f"imported {sum(counts.values())} images into {args.out}: "
            + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        )
        if skipped:
            print(f"skipped {len(skipped)}:")
            for line in skipped[:10]:
                print(f"  {line}")
            if len(skipped) > 10:
                print(f"  ... and {len(skipped) - 10} more")
        return 0
    folder = read_folder(args.dir)
    train_s, val_s = split(folder.samples, args.val_split)
    tc, vc = Counter(s.label for s in train_s), Counter(s.label for s in val_s)
    print(
        f"{args.dir}: {len(folder.samples)} images, {len(folder.labels)} classes; split by person: "
        f"{len(train_s)} train / {len(val_s)} validation"
    )
    print(f"{'class':<10}{'images':>8}{'train':>8}{'val':>8}")
    for label, n in folder.counts().items():
        print(f"{label:<10}{n:>8}{tc[label]:>8}{vc[label]:>8}")
    grid = args.dir / "samples.png"
    sample_grid(folder, grid)
    print(f"wrote {grid}")
    return 0
