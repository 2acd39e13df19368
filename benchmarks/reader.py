"""How the face reader errs on walkthroughs of held-out people: valence confusion per face, by face size,
for people who change expression and people who do not; each person's own baseline on and off.

    python -m benchmarks.reader                                   # the default's held-out twin
    python -m benchmarks.reader --model A.pt+B.pt --fps 30 --baseline 0 1.5
    python -m benchmarks.reader --walks DIR                       # reuse walkthroughs made there
    python -m benchmarks.reader --walks DIR --first-video 9 --videos 10   # another set of people

The walkthroughs are benchmarks.accuracy's (same seeds, same held-out people; made once under
--walks and reused). Per frame: valence right (a frame with a face in sight but no emotion is
wrong), over all frames and over the frames of groups in which nobody changes expression / in
which someone does (every group of benchmarks.synth has one change, so "no change" is the frames
before it). Per face (a true visible face; a missed face counts as "none"): the valence confusion,
the neutral faces read negative, by height; for the people who change and those who do not.
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from app.pipeline.config import PipelineConfig
from app.pipeline.protocols import EmotionClassifier
from app.pipeline.run import analyze
from app.pipeline.sources import open_source
from app.pipeline.types import EMOTIONS, VALENCE_OF, Analysis, Image, Valence
from benchmarks.accuracy import HEIGHT_BINS, Engines, held_out, match, walkthroughs
from benchmarks.shared import HELDOUT_DEFAULT, faces_dev, use_heldout_models
from benchmarks.synth import Walkthrough, load_people

NAMES = {Valence.POSITIVE: "pos", Valence.NEUTRAL: "neu", Valence.NEGATIVE: "neg", None: "none"}


class Confusion:
    """Per-face valence confusion (true -> read), overall, by height bin and by change / no change."""

    def __init__(self) -> None:
        self.cells: Counter[tuple[str, str, str, int]] = Counter()  # (who, true, read, bin)
        self.frames: Counter[tuple[str, bool]] = Counter()  # (part, right)

    def add(self, analysis: Analysis, walk: Walkthrough) -> None:
        changers = {c.person for c in walk.changes}
        change_frame = {walk.frames[c.frame - 1].group: c.frame for c in walk.changes}
        for f, truth in zip(analysis.frames, walk.frames, strict=True):
            matched = match(truth.faces, [x.box for x in f.faces])
            for t in truth.faces:
                if not t.visible:
                    continue
                b = min(int(t.h) // 20 * 20, HEIGHT_BINS[-1])
                i = matched.get(t.person)
                read = f.faces[i].valence if i is not None else None
                who = "changes" if t.person in changers else "steady"
                self.cells[(who, NAMES[t.valence], NAMES[read], b)] += 1
            if truth.valence is None:
                continue
            part = "before a change" if f.number < change_frame.get(truth.group, 10**9) else "after a change"
            self.frames[(part, f.emotion is truth.valence)] += 1
            self.frames[("all", f.emotion is truth.valence)] += 1

    def summary(self) -> dict[str, object]:
        out: dict[str, object] = {}
        for part in ("all", "before a change", "after a change"):
            n = self.frames[(part, True)] + self.frames[(part, False)]
            out[f"frames {part}"] = round(self.frames[(part, True)] / max(1, n), 4)
        for who in ("all", "steady", "changes"):
            cells: Counter[tuple[object, ...]] = Counter()
            for (w, t, r, b), n in self.cells.items():
                if who in ("all", w):
                    cells[(t, r)] += n
                    cells[(t, r, b)] += n
            total = sum(n for k, n in cells.items() if len(k) == 2)
            right = sum(n for k, n in cells.items() if len(k) == 2 and k[0] == k[1])
            neutral = sum(n for k, n in cells.items() if len(k) == 2 and k[0] == "neu")
            out[f"faces {who}"] = round(right / max(1, total), 4)
            out[f"neutral read negative, {who}"] = round(cells[("neu", "neg")] / max(1, neutral), 4)
            out[f"confusion {who}"] = {
                t: {r: cells[(t, r)] for r in ("pos", "neu", "neg", "none")} for t in ("pos", "neu", "neg")
            }
            by_bin = {}
            for b in HEIGHT_BINS:
                n = sum(cells[(t, r, b)] for t in ("pos", "neu", "neg") for r in ("pos", "neu", "neg", "none"))
                if n:
                    by_bin[f"{b}+" if b == HEIGHT_BINS[-1] else f"{b}-{b + 19}"] = round(
                        sum(cells[(t, t, b)] for t in ("pos", "neu", "neg")) / n, 3
                    )
            out[f"faces by height, {who}"] = by_bin
            out[f"missed by height, {who}"] = {
                label: round(sum(cells[(t, "none", b)] for t in ("pos", "neu", "neg")) / n, 3)
                for b in HEIGHT_BINS
                if (n := sum(cells[(t, r, b)] for t in ("pos", "neu", "neg") for r in ("pos", "neu", "neg", "none")))
                for label in [f"{b}+" if b == HEIGHT_BINS[-1] else f"{b}-{b + 19}"]
            }
        return out


class PriorShifted:
    """A reader whose negative labels' probabilities are multiplied by ``factor`` (then
    renormalised): a class prior moved towards negative (factor > 1) or away from it, for every
    reading, before reliability and smoothing see it. A measurement, not a product option."""

    def __init__(self, inner: EmotionClassifier, factor: float) -> None:
        self.inner, self.name, self.labels, self.batch_size = inner, inner.name, inner.labels, inner.batch_size
        self.scale = np.array([factor if VALENCE_OF[label] is Valence.NEGATIVE else 1.0 for label in EMOTIONS])

    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        p = self.inner.predict(crops) * self.scale
        out: npt.NDArray[np.float32] = (p / p.sum(axis=1, keepdims=True)).astype(np.float32)
        return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", nargs="+", default=[HELDOUT_DEFAULT], help="models (held-out twins by default)")
    parser.add_argument("--videos", type=int, default=8)
    parser.add_argument(
        "--first-video", type=int, default=1, help="number the walkthroughs from K (as benchmarks.accuracy's option)"
    )
    parser.add_argument("--fps", type=float, default=15.0)
    parser.add_argument("--baseline", type=float, nargs="+", default=[0.0], help="baseline_max_shift values (0: off)")
    parser.add_argument("--smooth", type=float, nargs="+", default=[2.0], help="smooth_tau_s values (0: off)")
    parser.add_argument("--forward", action="store_true", help="also forward-only smoothing (a live stream)")
    parser.add_argument(
        "--negative-prior",
        type=float,
        nargs="+",
        default=[1.0],
        help="multiply the negative labels' probabilities by each factor (1: as read; a measurement only)",
    )
    parser.add_argument("--walks", type=Path, default=Path("/work/cache-reader/walks"))
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args()
    use_heldout_models()
    args.walks.mkdir(parents=True, exist_ok=True)
    people = held_out(load_people(faces_dev()))
    walks = walkthroughs(people, args.videos, args.walks, fps=args.fps, first=args.first_video)
    engines = Engines()
    results = {}
    for model in args.model:
        for tau in args.smooth:
            for shift in args.baseline:
                for two, prior in itertools.product(
                    (True, False) if args.forward and tau > 0 else (True,), args.negative_prior
                ):
                    config = PipelineConfig.for_method(
                        "default", model=model, smooth_tau_s=tau, baseline_max_shift=shift, smooth_two_sided=two
                    )
                    total = Confusion()
                    classifier = engines.classifier(config)
                    if prior != 1.0:
                        classifier = PriorShifted(classifier, prior)
                    for walk in walks:
                        total.add(analyze(open_source(walk.path), config, engines.detector(config), classifier), walk)
                    name = f"{model} τ {tau:g}{'' if two else ' forward'} baseline {shift:g}"
                    name += f" negative prior {prior:g}" if prior != 1.0 else ""
                    results[name] = r = total.summary()
                    print(
                        f"{name}: frames {r['frames all']:.1%} (before a change {r['frames before a change']:.1%}, "
                        f"after {r['frames after a change']:.1%}); faces {r['faces all']:.1%} "
                        f"(steady {r['faces steady']:.1%}, changing {r['faces changes']:.1%}); neutral read negative "
                        f"{r['neutral read negative, all']:.1%} (steady {r['neutral read negative, steady']:.1%}); "
                        f"by height {r['faces by height, all']}; missed by height {r['missed by height, all']}",
                        flush=True,
                    )
                    print(f"   confusion {r['confusion all']}", flush=True)
    if args.json:
        meta = {"fps": args.fps, "first video": args.first_video, "videos": args.videos}
        args.json.write_text(json.dumps({**meta, "runs": results}, indent=2))


if __name__ == "__main__":
    main()
