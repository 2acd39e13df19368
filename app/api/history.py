"""The history page's aggregates: scenes per day and per site, each saying what it counts.

Every aggregate carries the methods and models of the analyses it counts (``methods``), so that
answers read with the paper's method are never silently summed with the default's. Each recording
counts once, with its latest analysis (``app/db/history.py``).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterable
from typing import Any

from app.db.history import SceneFact
from app.pipeline.shares import LEVEL, combine, from_mix, percent, shares_document, wilson

#: scene emotions, in the order the page stacks them; ``none``: no face in the scene
EMOTIONS = ("positive", "neutral", "negative", "none")


def methods(facts: Iterable[SceneFact]) -> list[dict[str, Any]]:
    """The (method, model) pairs the scenes were read with: scenes and recordings of each, most first."""
    scenes: Counter[tuple[str, str]] = Counter()
    recordings: dict[tuple[str, str], set[int]] = defaultdict(set)
    for f in facts:
        scenes[(f.method, f.model)] += 1
        recordings[(f.method, f.model)].add(f.recording_id)
    return [
        {"method": m, "model": mo, "scenes": n, "recordings": len(recordings[(m, mo)])}
        for (m, mo), n in sorted(scenes.items(), key=lambda kv: (-kv[1], kv[0]))
    ]


def _frame_shares(facts: list[SceneFact]) -> dict[str, Any]:
    """The group's frames told whole: its scenes' shares together, the interval over their people."""

    def labels(f: SceneFact) -> dict[str, object] | None:
        found = f.mix.get("labels")
        return found if isinstance(found, dict) else None

    return shares_document(combine(from_mix(f.mix, labels(f), f.people) for f in facts))


def _group(facts: list[SceneFact]) -> dict[str, Any]:
    counts = Counter(f.emotion or "none" for f in facts)
    total = len(facts)
    interval = {"unit": "scenes", "n": total, "level": LEVEL}
    for e in EMOTIONS:
        low, high = wilson(counts.get(e, 0) / total, total) if total else (0.0, 1.0)
        interval[e] = [percent(low), percent(high)]
    return {
        "scenes": total,
        "recordings": len({f.recording_id for f in facts}),
        "counts": {e: counts.get(e, 0) for e in EMOTIONS},
        "percent": {e: percent(counts.get(e, 0) / total) if total else 0.0 for e in EMOTIONS},
        "interval": interval,
        "shares": _frame_shares(facts),
        "methods": methods(facts),
    }


def aggregate(facts: list[SceneFact], *, available: list[SceneFact], excluded: int) -> dict[str, Any]:
    """The whole answer of GET /history: totals, what is counted, per day and per site.

    ``available``: the scenes the filters would show with any method and model (the picker's
    choices); ``excluded``: recordings left out because they are marked excluded.
    """
    by_day: dict[str, list[SceneFact]] = defaultdict(list)
    by_site: dict[str | None, list[SceneFact]] = defaultdict(list)
    reanalysed: set[int] = set()
    for f in facts:
        by_day[f.recorded_at.date().isoformat()].append(f)
        by_site[f.site].append(f)
        if f.analyses > 1:
            reanalysed.add(f.recording_id)
    return {
        "scenes": len(facts),
        "recordings": len({f.recording_id for f in facts}),
        "latest_only": True,
        "reanalysed": len(reanalysed),
        "excluded": excluded,
        "methods": methods(facts),
        "available": methods(available),
        "days": [{"day": d, **_group(by_day[d])} for d in sorted(by_day)],
        "sites": [
            {"site": s, **_group(by_site[s])} for s in sorted(by_site, key=lambda s: (s is None, (s or "").lower()))
        ],
    }
