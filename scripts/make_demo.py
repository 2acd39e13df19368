"""Make the demo recording `serve --demo` loads: a robot walking up to three groups.

    python scripts/make_demo.py [--faces ../shared/data/faces-dev] [--out app/assets/demo/walkthrough.mp4]

The groups are made of faces-dev photos (Apache-2.0, muxspace/facial_expressions): a happy group,
a sad one and a neutral one, of photos the default model reads as their label (so the demo shows
the product at work, not the model's errors: the benchmarks measure those). The robot sweeps its
camera (gently) across each group as it approaches; someone passes in front of one person. Light noise
keeps the MPEG-4 file under 2 MB. The photos used are listed in the licence file beside it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from app.pipeline.assets import ASSETS
from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.detect import make_detector
from app.pipeline.types import EMOTIONS, Valence
from benchmarks.synth import Group, Person, load_people, make_walkthrough

ROOT = Path(__file__).resolve().parents[1]
LICENCE = """The demo recording walkthrough.mp4 is made by scripts/make_demo.py from photos of the
faces-dev set of muxspace/facial_expressions (https://github.com/muxspace/facial_expressions),
licensed under the Apache License, Version 2.0 (http://www.apache.org/licenses/LICENSE-2.0).
The photos were resized, rotated, pasted on a synthetic background and MPEG-4 encoded.

Photos used, group by group:
"""


def confident(people: list[Person], config: PipelineConfig) -> dict[Valence, list[Person]]:
    """Each valence's photos the default model reads right, the surest first."""
    detector, classifier = make_detector(config), make_classifier(config.model)
    scored: dict[Valence, list[tuple[float, Person]]] = {v: [] for v in Valence}
    for p in people:
        boxes = detector.detect(p.image)
        if not boxes:
            continue
        box = max(boxes, key=lambda b: b.area)
        probs = classifier.predict([crop_face(p.image, box, config.crop_margin)])[0]
        if EMOTIONS[int(np.argmax(probs))] == p.label:
            scored[p.valence].append((float(probs.max()), p))
    return {v: [p for _, p in sorted(items, key=lambda t: -t[0])] for v, items in scored.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=ROOT.parent / "shared" / "data" / "faces-dev")
    parser.add_argument("--out", type=Path, default=ASSETS / "demo" / "walkthrough.mp4")
    parser.add_argument("--seconds-per-group", type=float, default=4.0)
    parser.add_argument("--fps", type=float, default=12.0, help="MPEG-4 here costs ~12 KB a frame: 144 frames < 2 MB")
    args = parser.parse_args()
    config = PipelineConfig()
    people = load_people(args.faces)
    best = confident(people, config)
    plan = [(Valence.POSITIVE, 3), (Valence.NEGATIVE, 3), (Valence.NEUTRAL, 2)]
    groups, used = [], set()
    for valence, size in plan:
        members = []
        for p in best[valence]:
            who = p.file.rsplit("_", 1)[0]
            if who not in used:
                used.add(who)
                members.append(p)
            if len(members) == size:
                break
        groups.append(Group(tuple(members)))
    walk = make_walkthrough(
        people,
        args.out,
        chosen=groups,
        seed=7,
        seconds_per_group=args.seconds_per_group,
        fps=args.fps,
        noise=2.0,
        light=0.3,
        change=False,
        sweep=0.4,
    )
    args.out.with_suffix(".json").unlink()  # the truth is for benchmarks; the demo ships the video only
    lines = [f"  group {i} ({g.valence}): " + ", ".join(p.file for p in g.people) for i, g in enumerate(groups, 1)]
    source_licence = (args.faces / "LICENSE").read_text(encoding="utf-8")
    (args.out.parent / "LICENSE.walkthrough").write_text(
        LICENCE + "\n".join(lines) + "\n\nThe licence of the photos (faces-dev/LICENSE):\n\n" + source_licence
    )
    size = args.out.stat().st_size
    print(f"wrote {args.out} ({len(walk.frames)} frames, {size / 1e6:.2f} MB) and its licence")


if __name__ == "__main__":
    main()
