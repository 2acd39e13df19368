"""The report's pictures, drawn on the server with matplotlib (Agg: no display, no network) as PNG,
in the dashboard's palette (read from static/css/app.css, the one place it is set)."""

from __future__ import annotations

import io
import re
from functools import cache
from typing import Any

from app.resources import static_dir

VALENCE_CODES = {"negative": 0, "neutral": 1, "positive": 2}
#: the picture's width in inches at its dpi: an A4 page's text width
WIDTH_IN, DPI = 7.2, 150


@cache
def palette() -> dict[str, str]:
    """``--positive``, ``--e-happy``... of app.css's :root, as {"positive": "#0072B2", "e-happy": ...}."""
    css = (static_dir() / "css" / "app.css").read_text()
    root = css[css.index(":root") : css.index("}", css.index(":root"))]
    return dict(re.findall(r"--([\w-]+):\s*(#[0-9a-fA-F]{3,8})", root))


def colour(valence: str | None) -> str:
    return palette()["noface" if valence is None else valence]


def _png(fig: Any) -> bytes:
    out = io.BytesIO()
    fig.savefig(out, format="png", dpi=DPI, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out.getvalue()


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def timeline_png(frames: list[dict[str, Any]], scenes: list[dict[str, Any]]) -> bytes:
    """Scenes, the valence of every frame, and the biggest face (the paper's Figure 2), over frames."""
    from matplotlib.colors import ListedColormap

    plt = _pyplot()
    fig, (ax_scenes, ax_strip, ax_size) = plt.subplots(
        3, 1, figsize=(WIDTH_IN, 3.3), sharex=True, gridspec_kw={"height_ratios": [0.55, 0.45, 2.2], "hspace": 0.08}
    )
    n = max(len(frames), max((s["end_frame"] for s in scenes), default=0), 1)
    for s in scenes:
        left, width = s["start_frame"] - 0.5, s["end_frame"] - s["start_frame"] + 1
        ax_scenes.barh(0, width, left=left, color=colour(s.get("emotion")), edgecolor="white", linewidth=1.5)
        if width > n / 25:
            ax_scenes.text(left + width / 2, 0, str(s["number"]), ha="center", va="center", color="white", fontsize=7)
    ax_scenes.set_yticks([0], ["scenes"])
    codes = [VALENCE_CODES.get(f.get("emotion") or "", 3) for f in frames] or [3]
    cmap = ListedColormap([colour("negative"), colour("neutral"), colour("positive"), colour(None)])
    ax_strip.imshow(
        [codes],
        aspect="auto",
        cmap=cmap,
        vmin=-0.5,
        vmax=3.5,
        extent=(0.5, len(codes) + 0.5, 0, 1),
        interpolation="nearest",
    )
    ax_strip.set_yticks([0.5], ["valence"])
    area = [max((face["w"] * face["h"] for face in f.get("faces") or []), default=0) for f in frames]
    ax_size.plot(range(1, len(area) + 1), area, color="#444", linewidth=0.9)
    for s in scenes[:-1]:
        for ax in (ax_scenes, ax_strip, ax_size):
            ax.axvline(s["end_frame"] + 0.5, color="#222", linewidth=0.8, linestyle="--")
    ax_size.set_ylabel("biggest face (px²)", fontsize=8)
    ax_size.set_xlabel("frame", fontsize=8)
    ax_size.set_xlim(0.5, n + 0.5)
    ax_size.set_ylim(bottom=0)
    for ax in (ax_scenes, ax_strip, ax_size):
        ax.tick_params(labelsize=7)
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
    return _png(fig)


def days_png(days: dict[str, dict[str, int]]) -> bytes:
    """Scenes per day, stacked by the group's emotion."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 2.6))
    labels = list(days) or ["–"]
    bottom = [0] * len(labels)
    for key in ("positive", "neutral", "negative", "none"):
        values = [days[d][key] for d in days] or [0]
        ax.bar(
            labels,
            values,
            bottom=bottom,
            width=0.6 if len(labels) > 3 else 0.3,
            color=colour(None if key == "none" else key),
            label="no face" if key == "none" else key,
        )
        bottom = [b + v for b, v in zip(bottom, values, strict=True)]
    ax.set_ylabel("scenes", fontsize=8)
    ax.tick_params(labelsize=7)
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    if len(labels) < 4:  # a day or three: bars of a sensible width, not the whole axis
        ax.set_xlim(-1.5, len(labels) + 0.5)
    ax.legend(fontsize=7, ncols=4, loc="lower left", bbox_to_anchor=(0, 1.0), frameon=False)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    if len(labels) > 8:
        fig.autofmt_xdate()
    return _png(fig)
