"""A long recording's timeline in a real chromium: a handful of small requests on opening, and bins
re-requested for the view as it is zoomed and panned (buttons, wheel, keys, drag)."""

from __future__ import annotations

import json
import re
import urllib.request
from urllib.parse import parse_qs, urlparse

from benchmarks.long import seed_recording
from tests.web.conftest import Server, shot

FRAMES = 20_000
CODE = {"negative": 0, "neutral": 1, "positive": 2}


def api(server: Server, path: str):  # type: ignore[no-untyped-def]
    with urllib.request.urlopen(server.url + path, timeout=30) as r:
        return json.loads(r.read())


def dominant(emotions: dict[str, list[int]], i: int) -> int | None:
    counts = [emotions[v][i] for v in ("positive", "neutral", "negative", "none")]
    best = counts.index(max(counts))
    return None if best == 3 else CODE[("positive", "neutral", "negative")[best]]


def drawn(page):  # type: ignore[no-untyped-def]
    return page.evaluate(
        """() => { const d = document.getElementById('timeline').data;
                   const strip = d.find(t => t.type === 'heatmap' && t.y[0] === 'valence');
                   const blocks = d.find(t => t.name && t.name.startsWith('block'));
                   return { x: strip.x, z: strip.z[0], blocks: blocks.x.length,
                            view: document.getElementById('timeline').dataset.view }; }"""
    )


def timeline_requests(urls: list[str]) -> list[dict[str, str]]:
    return [
        {k: v[0] for k, v in parse_qs(urlparse(u).query).items()} | {"url": u}
        for u in urls
        if urlparse(u).path.endswith("/timeline")
    ]


def assert_drawn_as_served(server: Server, page, request: dict[str, str]) -> dict:  # type: ignore[no-untyped-def, type-arg]
    url = urlparse(request["url"])
    body = api(server, f"{url.path}?{url.query}")
    shown = drawn(page)
    assert len(shown["z"]) == body["bins"]
    assert shown["z"] == [dominant(body["emotions"], i) for i in range(body["bins"])]
    assert shown["view"] == f"{body['start']}-{body['end']}"
    return body  # type: ignore[no-any-return]


def wait_view_change(page, before: str) -> None:  # type: ignore[no-untyped-def]
    page.wait_for_function(f"document.getElementById('timeline').dataset.view !== '{before}'", timeout=15_000)
    page.wait_for_timeout(400)  # let a debounced follow-up request land, if any


def test_zoom_and_pan_ask_for_the_bins_in_view(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    rid, _ = seed_recording(server.data, FRAMES)
    urls: list[str] = []
    page.on("request", lambda r: urls.append(r.url) if "/api/v1/" in r.url else None)
    page.goto(f"{server.url}/recordings/{rid}")
    page.wait_for_function("document.getElementById('timeline').data !== undefined")
    page.wait_for_function("document.getElementById('face-list').children.length > 0")

    # opening: a handful of small requests, each once, no frame list: the recording, its timeline bins,
    # scenes, analyses, people, the inspector's one frame and its picture, the staff labels and their agreement
    paths = [urlparse(u).path for u in urls]
    small = {"", "/timeline", "/scenes", "/analyses", "/people", "/frame", "/frame.jpg", "/labels", "/agreement"}
    kinds = [re.sub(r"/frames/\d+", "/frame", p.removeprefix(f"/api/v1/recordings/{rid}")) for p in paths]
    assert sorted(kinds) == sorted(set(kinds)) and set(kinds) <= small, urls
    assert not any(p.endswith("/frames") for p in paths), paths
    assert sum(re.search(r"/frames/\d+$", p) is not None for p in paths) == 1  # the inspector's one frame
    (first,) = timeline_requests(urls)
    body = assert_drawn_as_served(server, page, first)
    assert body["start"] == 1 and body["end"] == FRAMES and body["bin_frames"] > 1 and body["blocks"] is None
    assert page.locator(".scene-card").count() == len(api(server, f"/api/v1/recordings/{rid}/scenes")["data"])
    shot(page, "timeline-long")

    # buttons: two quick clicks compose into one debounced request for a quarter of the recording
    before = len(timeline_requests(urls))
    page.click("#zoom-in")
    page.click("#zoom-in")
    wait_view_change(page, f"1-{FRAMES}")
    new = timeline_requests(urls)[before:]
    assert len(new) == 1, new
    body = assert_drawn_as_served(server, page, new[-1])
    assert body["end"] - body["start"] + 1 == FRAMES // 4

    # keys: Shift+→ pans right by a quarter of the view
    view = drawn(page)["view"]
    before = len(timeline_requests(urls))
    page.keyboard.press("Shift+ArrowRight")
    wait_view_change(page, view)
    body = assert_drawn_as_served(server, page, timeline_requests(urls)[-1])
    assert body["start"] == int(view.split("-")[0]) + FRAMES // 16

    # the wheel: a burst of wheel steps is one request (or two: debounced), the view narrows
    view = drawn(page)["view"]
    before = len(timeline_requests(urls))
    plot = page.locator("#timeline .nsewdrag").nth(1).bounding_box()
    page.mouse.move(plot["x"] + plot["width"] / 2, plot["y"] + plot["height"] / 2)
    page.evaluate(
        """([x, y]) => { const target = document.querySelectorAll('#timeline .nsewdrag')[1];
                         for (let i = 0; i < 6; i++) target.dispatchEvent(new WheelEvent('wheel',
                           { deltaY: -120, clientX: x, clientY: y, bubbles: true, cancelable: true })); }""",
        [plot["x"] + plot["width"] / 2, plot["y"] + plot["height"] / 2],
    )  # a burst of six wheel steps, at once
    wait_view_change(page, view)
    assert 1 <= len(timeline_requests(urls)) - before <= 2
    body = assert_drawn_as_served(server, page, timeline_requests(urls)[-1])
    lo, hi = (int(v) for v in view.split("-"))
    assert body["end"] - body["start"] < hi - lo

    # drag: panning to the left shows earlier frames
    view = drawn(page)["view"]
    page.mouse.move(plot["x"] + plot["width"] * 0.3, plot["y"] + plot["height"] / 2)
    page.mouse.down()
    page.mouse.move(plot["x"] + plot["width"] * 0.6, plot["y"] + plot["height"] / 2, steps=8)
    page.mouse.up()
    wait_view_change(page, view)
    body = assert_drawn_as_served(server, page, timeline_requests(urls)[-1])
    assert body["start"] < int(view.split("-")[0])

    # deep in: one frame a column, frame detail for the window, the block maxima of Figure 2
    for _ in range(6):
        view = drawn(page)["view"]
        if int(view.split("-")[1]) - int(view.split("-")[0]) < 500:
            break
        page.click("#zoom-in")
        wait_view_change(page, view)
    page.wait_for_timeout(500)
    body = assert_drawn_as_served(server, page, timeline_requests(urls)[-1])
    assert body["bin_frames"] == 1 and body["blocks"] is not None and drawn(page)["blocks"] > 0
    windows = [u for u in urls if urlparse(u).path.endswith("/frames")]
    assert windows and "start=" in windows[-1] and "end=" in windows[-1]
    shot(page, "timeline-long-zoomed")

    # back to the whole recording
    view = drawn(page)["view"]
    page.click("#zoom-all")
    wait_view_change(page, view)
    assert drawn(page)["view"] == f"1-{FRAMES}"
