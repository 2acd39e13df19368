"""Redraw the paper's figures from a real run, for the docs site's "How it works" page.

    python scripts/plot_docs_figures.py [ANALYSIS.json] [--out docs/img]

ANALYSIS.json is a ``groupmood analyze VIDEO --json`` document; without one, the demo walkthrough
(``app/assets/demo/walkthrough.mp4``) is analysed first (about 10 s of CPU). Writes:

- ``face-size.png``: the paper's Figure 2 — the biggest face of every frame, each block of β
  frames summed up (its maximum, the paper's rule; its median, the default's) and the scene cuts
  of both rules (``app/pipeline/scenes.py``, on the same faces);
- ``valence.png``: each frame's group valence and each face track's valence over time, scene bands
  behind them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from app.pipeline.scenes import biggest_face_per_block, scene_cuts, segment_scenes  # noqa: E402

#: the dashboard's colours (Okabe-Ito): positive blue, neutral grey, negative vermillion
COLOURS = {"positive": "#0072B2", "neutral": "#999999", "negative": "#D55E00"}
DEMO = ROOT / "app" / "assets" / "demo" / "walkthrough.mp4"


def load(path: Path | None) -> dict[str, Any]:
    if path is not None:
        return json.loads(path.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "walkthrough.json"
        subprocess.run(
            [sys.executable, "-m", "app.cli", "analyze", str(DEMO), "--json", str(out), "--quiet"], check=True
        )
        return json.loads(out.read_text())


def biggest_areas(doc: dict[str, Any]) -> list[float]:
    return [max((f["w"] * f["h"] for f in frame["faces"]), default=0.0) for frame in doc["frames"]]


def face_size_figure(doc: dict[str, Any], out: Path) -> None:
    beta = int(doc["settings"]["beta"])
    areas = biggest_areas(doc)
    heights = [a**0.5 for a in areas]  # the side of a square of that area: pixels, as a face's size reads
    frames = list(range(1, len(areas) + 1))
    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=110)
    ax.plot(frames, heights, color="#555555", lw=1, label="biggest face of each frame")
    for stat, colour, marker, label in (
        ("max", "#D55E00", "o", f"block maximum (the paper's rule, β = {beta})"),
        ("median", "#0072B2", "s", "block median (the default)"),
    ):
        blocks = biggest_face_per_block(areas, beta, stat)
        xs = [(b.start + b.end) / 2 for b in blocks if b.biggest_frame]
        ys = [b.biggest_area**0.5 for b in blocks if b.biggest_frame]
        ax.plot(xs, ys, marker=marker, ls="", color=colour, ms=5, label=label)
    paper_cuts = scene_cuts(biggest_face_per_block(areas, beta, "max"), 0.0)
    default_cuts = [s.end_frame for s in segment_scenes(areas, beta, 0.25, "median")][:-1]
    for i, cut in enumerate(paper_cuts):
        ax.axvline(cut + 0.5, color="#D55E00", ls=":", lw=1, label="paper's cuts" if i == 0 else None)
    for i, cut in enumerate(default_cuts):
        ax.axvline(cut + 0.5, color="#0072B2", ls="--", lw=1.6, label="default's cuts (25% drop)" if i == 0 else None)
    ax.set_xlabel("frame")
    ax.set_ylabel("face size (√area, px)")
    name = Path(doc["source"]["path"]).name
    ax.set_title(
        f"{name}: {len(paper_cuts) + 1} scenes by the paper's rule, {len(default_cuts) + 1} by the default's",
        fontsize=10,
    )
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    ax.set_xlim(1, len(areas))
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def valence_figure(doc: dict[str, Any], out: Path) -> None:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 3.6), dpi=110, sharex=True, height_ratios=[1, 3])
    level = {"negative": -1, "neutral": 0, "positive": 1}
    for scene in doc["scenes"]:
        for ax in (top, bottom):
            ax.axvspan(
                scene["start_frame"] - 0.5,
                scene["end_frame"] + 0.5,
                color=COLOURS.get(scene["emotion"] or "", "#ffffff"),
                alpha=0.12,
            )
        bottom.text(
            (scene["start_frame"] + scene["end_frame"]) / 2,
            1.35,
            f"scene {scene['number']}: {scene['emotion']}",
            ha="center",
            fontsize=8,
        )
    for frame in doc["frames"]:
        if frame["emotion"]:
            top.bar(frame["number"], 1, width=1, color=COLOURS[frame["emotion"]])
    tracks: dict[int, list[tuple[int, float]]] = {}
    for frame in doc["frames"]:
        for face in frame["faces"]:
            if face.get("track") is not None and face.get("valence"):
                tracks.setdefault(face["track"], []).append((frame["number"], level[face["valence"]]))
    for i, (_track, points) in enumerate(sorted(tracks.items())):
        jitter = (i % 5 - 2) * 0.05
        bottom.plot([p[0] for p in points], [p[1] + jitter for p in points], lw=1, alpha=0.8)
    top.set_yticks([])
    top.set_ylabel("frame", rotation=0, ha="right", va="center", fontsize=8)
    bottom.set_yticks([-1, 0, 1], ["negative", "neutral", "positive"])
    bottom.set_ylim(-1.5, 1.6)
    bottom.set_xlabel("frame")
    bottom.set_title("each face track's valence (one line a track), the frame's fused valence above", fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("analysis", nargs="?", type=Path, help="a groupmood analyze --json document")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    args = parser.parse_args(argv)
    doc = load(args.analysis)
    args.out.mkdir(parents=True, exist_ok=True)
    face_size_figure(doc, args.out / "face-size.png")
    valence_figure(doc, args.out / "valence.png")
    print(f"wrote {args.out / 'face-size.png'} and {args.out / 'valence.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
