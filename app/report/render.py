"""A report as one self-contained HTML document (templates/report.html, static/css/report.css
inlined, pictures as data URIs): the same bytes for the dashboard's page and the CLI's file."""

from __future__ import annotations

import base64
from datetime import UTC, datetime
from typing import Any

from jinja2 import Environment, FileSystemLoader, select_autoescape

from app import __version__
from app.report.charts import days_png, palette, timeline_png
from app.report.facts import RecordingFacts, SiteFacts
from app.resources import static_dir, templates_dir

METHODS = {
    "default": "YuNet face detection (small faces looked for again on the frame scaled up), Kalman face tracks, "
    "each face's emotion read by the chosen model, weighted by its reliability and smoothed along its track; "
    "scenes cut where the biggest face of a block of β frames shrinks.",
    "paper": "Viola–Jones face detection, the FER2013 mini-Xception, no tracking or smoothing, predominant "
    "fusion, a scene cut wherever the biggest face of a block of β frames is smaller than the block before "
    "(Quiroz et al. 2022, Algorithm 1).",
}
FUSIONS = {
    "predominant": "the most frequent face valence of a frame",
    "area": "face valences weighted by face area (near people count more)",
    "mean": "the mean of the faces' probabilities",
}


def data_uri(data: bytes, media: str) -> str:
    return f"data:{media};base64,{base64.b64encode(data).decode()}"


def _env() -> Environment:
    env = Environment(loader=FileSystemLoader(str(templates_dir())), autoescape=select_autoescape(["html"]))
    env.filters["pct"] = lambda v: "–" if v is None else f"{v:.0f}%"
    env.filters["seconds"] = _seconds
    return env


def _seconds(value: float | None) -> str:
    if value is None:
        return "–"
    m, s = divmod(round(value), 60)
    return f"{m} min {s} s" if m else f"{s} s"


def _models() -> dict[str, str]:
    from app.pipeline.models import available_models

    return available_models()


def _common(title: str) -> dict[str, Any]:
    return {
        "title": title,
        "css": (static_dir() / "css" / "report.css").read_text(),
        "palette": palette(),
        "version": __version__,
        "generated": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "methods": METHODS,
        "fusions": FUSIONS,
        "models": _models(),
    }


def render_recording(facts: RecordingFacts, keyframes: dict[int, bytes]) -> str:
    """``keyframes``: scene number -> JPEG bytes (scenes without one show none)."""
    pictures = {n: data_uri(jpeg, "image/jpeg") for n, jpeg in keyframes.items()}
    timeline = data_uri(timeline_png(facts.frames, facts.scenes), "image/png") if facts.frames else None
    context = _common(f"Report: {facts.meta.title}")
    context.update(kind="recording", r=facts, keyframes=pictures, timeline=timeline)
    return _env().get_template("report.html").render(context)


def render_site(facts: SiteFacts) -> str:
    context = _common(f"Report: {facts.site}")
    days = data_uri(days_png(facts.days), "image/png") if facts.days else None
    settings: list[dict[str, Any]] = []
    for r in facts.recordings:  # each distinct method once, in the order met
        if r.settings not in settings:
            settings.append(r.settings)
    context.update(kind="site", s=facts, days=days, settings=settings)
    return _env().get_template("report.html").render(context)
