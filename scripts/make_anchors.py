"""Make a parent model's anchors file: its readings of the base training photos, with their labels.

    python scripts/make_anchors.py                      # the default model -> app/assets/models/
    python scripts/make_anchors.py --heldout            # its held-out twin -> benchmarks/models/

A site adapter (app/training/adapt.py) is fitted on the site's labelled faces together with these
anchors, so that it keeps reading the base photos as the parent does. The photos are faces-dev and
faces-extra (../shared/data, Apache-2.0, muxspace/facial_expressions), cropped as training crops
them; at most ``--per-class`` photos of each emotion (seeded), so that neutral and happy, most of
faces-extra, do not outweigh the rest. For the held-out twin only the people it was trained on are
used (the held-out people are the benchmark's site). The file holds float16 log-probabilities and
label indices: numbers, no image.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.pipeline.models import DEFAULT_MODEL  # noqa: E402
from app.pipeline.types import EMOTIONS  # noqa: E402
from app.training.adapt import anchors_path  # noqa: E402
from app.training.anchors import write_anchors  # noqa: E402
from benchmarks.adapt_site import cached_readings, photos  # noqa: E402
from benchmarks.shared import HELDOUT_DEFAULT, HELDOUT_MODELS, use_heldout_models  # noqa: E402

NOTE = """anchors-{stem}.npz: numbers derived from photos, no image.

The log-probabilities (float16) that the emotion model {parent} gives {n} face photos of
muxspace/facial_expressions (faces-dev and faces-extra; Apache-2.0, licence below), with the
photos' emotion labels as indices into ({emotions}). A site adapter is fitted with them
(groupmood adapt). Made by scripts/make_anchors.py{flag}.

"""
#: the Apache-2.0 text, as the other licence files beside the models carry it
APACHE = ROOT / "app" / "assets" / "models" / "LICENSE.minixception-ft"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--heldout", action="store_true", help="the default model's held-out twin (benchmarks)")
    parser.add_argument("--per-class", type=int, default=800)
    parser.add_argument("--cache", type=Path, default=Path("/work/cache-adapt"))
    args = parser.parse_args()
    if args.heldout:
        use_heldout_models()
    parent = HELDOUT_DEFAULT if args.heldout else DEFAULT_MODEL
    all_photos = photos()
    if not all_photos:
        raise SystemExit("no photos: needs ../shared/data/faces-dev (set GROUPMOOD_SHARED)")
    rows = [i for i, p in enumerate(all_photos) if not (args.heldout and p.held_out)]
    rng = np.random.default_rng(0)
    chosen: list[int] = []
    for emotion in EMOTIONS:
        of = [i for i in rows if all_photos[i].label == emotion]
        chosen += sorted(rng.permutation(of)[: args.per_class].tolist()) if len(of) > args.per_class else of
    chosen.sort()
    logp = cached_readings(parent, "plain", all_photos, list(range(len(all_photos))), args.cache, print)
    z = logp[chosen]
    labels = [all_photos[k].label for k in chosen]
    folder = HELDOUT_MODELS if args.heldout else ROOT / "app" / "assets" / "models"
    path = anchors_path(parent, folder)
    write_anchors(path, parent, z, labels, note=f"scripts/make_anchors.py{' --heldout' if args.heldout else ''}")
    stem = path.stem.removeprefix("anchors-")
    note = NOTE.format(
        stem=stem,
        parent=parent,
        n=int(np.isfinite(z).all(axis=1).sum()),
        emotions=", ".join(EMOTIONS),
        flag=" --heldout" if args.heldout else "",
    )
    apache = APACHE.read_text(encoding="utf-8")
    licence = note + apache[apache.index("                                 Apache License") :]
    path.with_name(f"LICENSE.anchors-{stem}").write_text(licence, encoding="utf-8")
    counts = {e: labels.count(e) for e in EMOTIONS}
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KB, {len(labels)} photos: {counts})")


if __name__ == "__main__":
    main()
