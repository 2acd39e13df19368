"""The history page in a real chromium against a real server: only each recording's latest analysis
counts, every aggregate names the method and model it counts, filters by method leave the others
out, excluded recordings stay out; the recordings list excludes and deletes (asking first).

Analyses of the first test are written as the worker writes them (``persist.write_analysis`` through
the single writer, with the engine's own result types), so that their methods and days are known;
the delete test analyses a real clip with the real worker, so that there are real files to remove.
"""

from __future__ import annotations

import csv
import io
import json
import urllib.error
import urllib.request
from datetime import datetime
from pathlib import Path
from typing import Any

from app.pipeline.shares import frame_shares
from app.pipeline.types import EMOTIONS, Analysis, Face, FaceBox, FrameResult, Scene, SourceInfo, Valence
from tests.conftest import VIDEOS
from tests.web.conftest import Server, shot

LABEL = {Valence.POSITIVE: "happy", Valence.NEUTRAL: "neutral", Valence.NEGATIVE: "sad"}


def api(server: Server, path: str, method: str = "GET", body: Any = None) -> Any:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(server.url + path, data=data, method=method)
    if data is not None:
        request.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(request, timeout=30) as r:
        raw = r.read()
        return json.loads(raw) if raw and r.headers.get_content_type() == "application/json" else raw


def analysis(moods: list[list[Valence | None]], settings: dict[str, Any]) -> Analysis:
    """An engine result: a scene per list of frame valences, one face a frame read as its valence."""
    frames: list[FrameResult] = []
    scenes: list[Scene] = []
    for number, mood in enumerate(moods, 1):
        start = len(frames) + 1
        for v in mood:
            n = len(frames) + 1
            faces = ()
            if v is not None:
                probs = tuple(0.7 if e == LABEL[v] else 0.05 for e in EMOTIONS)
                faces = (Face(FaceBox(100.0, 80.0, 90.0, 100.0, 0.9), probs, number, 0.8),)
            frames.append(FrameResult(n, (n - 1) / 10, None, faces, v, confidence=0.8))
        emotion = frame_shares(frames[start - 1 :]).predominant  # the engine's rule: a plain frame majority
        scenes.append(Scene(number, start, len(frames), emotion, start, 1))
    source = SourceInfo("seeded", len(frames), 10.0, 640, 360)
    return Analysis(source, settings, frames, tuple(scenes), frame_shares(frames).predominant)


def seed(data: Path, title: str, site: str, day: str, analyses: list[Analysis], excluded: bool = False) -> int:
    """A recording of ``site`` made on ``day``, analysed once per analysis (the last one counts)."""
    from app.db import repository as repo
    from app.db.models import RecordingStatus
    from app.db.session import make_engine, make_sessionmaker
    from app.settings import Settings
    from app.worker import persist
    from app.worker.writer import Writer

    engine = make_engine(Settings(data_dir=data).db_url)
    writer = Writer(make_sessionmaker(engine))

    def create(session: Any) -> int:
        rec = repo.create_recording(
            session, title=title, kind="upload", status=RecordingStatus.RUNNING, site=site, settings={}
        )
        rec.created_at = datetime.fromisoformat(f"{day}T10:00:00")
        rec.excluded = excluded
        return int(rec.id)

    try:
        rid = writer.call(create)
        for a in analyses:
            writer.call(persist.write_frames, recording_id=rid, rows=list(a.frames))
            writer.call(persist.write_analysis, recording_id=rid, analysis=a, keyframes={}, job_id=None)
        return rid
    finally:
        writer.close()
        engine.dispose()


P, U, N = Valence.POSITIVE, Valence.NEUTRAL, Valence.NEGATIVE
DEFAULT = {"method": "default", "model": "faceapi-ft+minixception-ft", "beta": 10, "fusion": "predominant"}
PAPER = {"method": "paper", "model": "minixception", "beta": 10, "fusion": "predominant"}


def test_history_counts_latest_analysis_filters_by_method_and_leaves_excluded_out(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    # Museum: analysed with the default method (all negative), then again with the paper's (2 positive
    # scenes, 1 neutral): only the paper's answer counts
    museum = seed(
        server.data,
        "Museum morning",
        "Museum",
        "2026-12-14",
        [analysis([[N] * 6, [N] * 6, [N] * 6], DEFAULT), analysis([[P] * 6, [P] * 6, [U] * 6], PAPER)],
    )
    # Cafe: equal thirds, a scene each: the recording is mixed
    cafe = seed(server.data, "Cafe noon", "Cafe", "2026-12-15", [analysis([[P] * 4, [U] * 4, [N] * 4], DEFAULT)])
    test = seed(
        server.data, "Camera test", "Browser camera", "2026-12-15", [analysis([[P] * 4], DEFAULT)], excluded=True
    )

    everything = api(server, "/api/v1/history")
    assert (everything["scenes"], everything["recordings"], everything["reanalysed"], everything["excluded"]) == (
        6,
        2,
        1,
        1,
    )
    museum_site = next(s for s in everything["sites"] if s["site"] == "Museum")
    assert museum_site["counts"] == {"positive": 2, "neutral": 1, "negative": 0, "none": 0}
    assert museum_site["methods"] == [{"method": "paper", "model": "minixception", "scenes": 3, "recordings": 1}]
    assert "Browser camera" not in {s["site"] for s in everything["sites"]}

    page.goto(server.url + "/history")
    page.wait_for_function("() => document.body.dataset.loaded !== undefined")
    assert "2 methods or models" in page.locator("#mixed-methods").inner_text()
    assert "1 excluded recording left out" in page.locator("#counted-text").inner_text()
    assert "only the latest analysis counts" in page.locator("#counted-text").inner_text()
    table = page.locator("#rows tr[data-recording]")
    assert table.count() == 6
    assert page.locator(f'#rows tr[data-recording="{museum}"]').first.inner_text().count("paper · minixception") == 1
    assert page.locator(f'#rows tr[data-recording="{test}"]').count() == 0
    # integer axis: whole scenes only
    ticks = page.evaluate("document.getElementById('chart')._fullLayout.yaxis._vals.map(v => v.x)")
    assert ticks and all(float(t).is_integer() for t in ticks)
    # counts beside percentages on the site bars
    texts = page.evaluate("document.getElementById('sites-chart').data.map(t => t.text)")
    assert [t[next(i for i, s in enumerate(everything["sites"]) if s["site"] == "Museum")] for t in texts] == [
        "67% (2)",
        "33% (1)",
        "",
        "",
    ]
    shot(page, "history-all")

    page.select_option("#method", "default")
    page.wait_for_function("() => document.body.dataset.loaded.includes('method=default')")
    assert page.locator("#mixed-methods").is_hidden()
    assert "read with method default · faceapi-ft+minixception-ft" in page.locator("#counted-text").inner_text()
    rows = page.locator("#rows tr[data-recording]")
    assert rows.count() == 3
    assert {rows.nth(i).get_attribute("data-recording") for i in range(3)} == {str(cafe)}
    sites = page.evaluate("document.getElementById('sites-chart').data[0].y")
    assert sites == ["Cafe (3 scenes)"]
    shot(page, "history-default-method")

    page.check("#excluded")
    page.wait_for_function("() => document.body.dataset.loaded.includes('excluded=true')")
    assert page.locator(f'#rows tr[data-recording="{test}"]').count() == 1

    # the CSV link exports the table as filtered
    href = page.locator("#csv").get_attribute("href")
    rows_csv = list(csv.DictReader(io.StringIO(api(server, href).decode())))
    assert sorted((r["recording_id"], r["method"], r["excluded"]) for r in rows_csv) == sorted(
        [(str(cafe), "default", "0")] * 3 + [(str(test), "default", "1")]
    )

    # the site's frames with a face, each person once in the interval: a third each, 3 people
    cafe_site = next(s for s in everything["sites"] if s["site"] == "Cafe")
    assert cafe_site["shares"]["percent"] == {"positive": 33.3, "neutral": 33.3, "negative": 33.3}
    assert cafe_site["shares"]["mixed"] is True and cafe_site["shares"]["interval"]["n"] == 3
    assert (
        cafe_site["interval"]["n"] == 3
        and cafe_site["interval"]["positive"][0] < 33.3 < cafe_site["interval"]["positive"][1]
    )


def test_a_recording_of_equal_thirds_is_shown_mixed_with_its_three_shares(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    # a scene a third: positive, neutral, negative (a person each); and one scene of thirds itself
    rid = seed(
        server.data,
        "Thirds",
        "Lab",
        "2026-12-16",
        [analysis([[P] * 6, [U] * 6, [N] * 6, [P, U, N] * 2], DEFAULT)],
    )
    answer = api(server, f"/api/v1/recordings/{rid}")
    assert answer["shares"]["mixed"] is True
    people = api(server, f"/api/v1/recordings/{rid}/people")["data"]
    assert [p["track"] for p in people] == [1, 2, 3, 4]

    page.goto(f"{server.url}/recordings/{rid}")
    headline = page.locator("#video-emotion .mood")
    headline.wait_for()
    assert headline.get_attribute("data-mixed") == "true"
    assert headline.locator(".badge").inner_text() == "mixed"
    assert headline.locator(".pct").inner_text() == "33% positive · 33% neutral · 33% negative"
    page.wait_for_selector(".scene-card")
    cards = page.locator(".scene-card")
    assert [cards.nth(i).locator(".scene-title .badge").inner_text() for i in range(4)] == [
        "positive",
        "neutral",
        "negative",
        "mixed",
    ]
    assert cards.nth(0).locator(".scene-title .pct").inner_text() == "100% positive · 0% neutral · 0% negative"
    # the people of each scene on its card, and a lane each under the timeline
    assert [cards.nth(i).locator(".person").count() for i in range(4)] == [1, 1, 1, 1]
    lanes = page.locator("#lanes .lane[data-lane^='person-']")
    assert lanes.count() == 4
    assert "mixed" in lanes.nth(3).locator(".lane-bar").get_attribute("class").split()
    # zoomed in this far, each person's own frames are drawn in their lane: person 4's scene is
    # positive, neutral, negative, twice (frames 19-24), person 1 is seen in frames 1-6 only
    page.wait_for_function("() => document.querySelector('#lanes canvas[data-track=\"4\"]').dataset.view === '1-24'")
    colours = page.evaluate(
        """() => { const out = {};
             for (const c of document.querySelectorAll('#lanes canvas.lane-frames')) {
               const g = c.getContext('2d'), col = c.width / 24;
               out[c.dataset.track] = [...Array(24).keys()].map((i) => {
                 const [r, gr, b, a] = g.getImageData(Math.floor((i + 0.5) * col), c.height / 2, 1, 1).data;
                 return a ? `${r},${gr},${b}` : null; }); }
             return out; }"""
    )
    blue, grey, orange = "0,114,178", "138,138,138", "213,94,0"
    assert colours["1"] == [blue] * 6 + [None] * 18
    assert colours["4"] == [None] * 18 + [blue, grey, orange] * 2
    shot(page, "timeline-thirds")

    page.goto(server.url + "/")
    row = page.locator(f'tr[data-id="{rid}"]')
    row.wait_for()
    assert row.locator(".mood .badge").inner_text() == "mixed"
    assert row.locator(".mood .pct").inner_text() == "33% positive · 33% neutral · 33% negative"
    shot(page, "recordings-thirds")


def stream_test(server: Server, frames: int) -> int:
    """A stream as the camera page sends it when "Test stream" is ticked; returns its recording id."""
    from websockets.sync.client import connect

    from tests.service.test_stream import jpeg_frames

    with connect(server.url.replace("http", "ws") + "/api/v1/stream", open_timeout=10, close_timeout=10) as ws:
        ws.send(json.dumps({"site": "Browser camera", "robot": "browser", "fps": 10, "test": True}))
        ready = json.loads(ws.recv(timeout=60))
        assert ready["type"] == "ready"
        for jpeg in jpeg_frames(VIDEOS / "single_face.mp4", limit=frames):
            ws.send(jpeg)
            json.loads(ws.recv(timeout=60))
        ws.send("end")
        assert json.loads(ws.recv(timeout=120))["type"] == "closed"
    return int(ready["recording"])


def test_recordings_list_excludes_and_deletes_after_asking(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    page.goto(server.url + "/live/camera")
    assert page.locator("#test").is_checked()  # the camera page marks its stream a test unless unticked
    page.goto(server.url + "/")
    page.set_input_files("#file", str(VIDEOS / "single_face.mp4"))
    page.fill("#site", "Rehearsal")
    page.click("#upload-button")
    page.wait_for_function(
        "() => document.querySelector('tr[data-status]')?.dataset.status === 'done'", timeout=120_000
    )
    row = page.locator("tr[data-status]").first
    rid = int(row.get_attribute("data-id"))
    uploads = [p for p in (server.data / "uploads").iterdir() if p.is_file()]
    keyframes = server.data / "keyframes" / str(rid)
    assert len(uploads) == 1 and any(keyframes.glob("*.jpg"))

    # the camera page's test stream is stored excluded; the upload counts
    camera = stream_test(server, frames=6)
    assert api(server, f"/api/v1/recordings/{camera}")["excluded"] is True
    assert [s["site"] for s in api(server, "/api/v1/history")["sites"]] == ["Rehearsal"]
    page.reload()
    assert not page.locator(f'tr[data-id="{camera}"] .in-history').is_checked()
    assert page.locator(f'tr[data-id="{rid}"] .in-history').is_checked()

    # untick "In history": the recording is excluded, and history leaves it out
    row = page.locator(f'tr[data-id="{rid}"]')
    row.locator(".in-history").uncheck()
    page.get_by_text("is left out of history").wait_for()
    assert api(server, f"/api/v1/recordings/{rid}")["excluded"] is True
    history = api(server, "/api/v1/history")
    assert (history["scenes"], history["excluded"]) == (0, 2)
    assert api(server, "/api/v1/history?excluded=true")["recordings"] == 2
    page.goto(server.url + "/history")
    page.wait_for_function("() => document.body.dataset.loaded !== undefined")
    assert page.locator("#empty").is_visible()
    assert "2 excluded recordings left out" in page.locator("#counted-text").inner_text()
    shot(page, "history-only-excluded")
    page.goto(server.url + "/")
    row.wait_for()

    # delete asks first: cancelling keeps everything
    row.locator("button.delete").click()
    dialog = page.locator("#delete-dialog")
    dialog.wait_for(state="visible")
    assert "single_face.mp4" in dialog.inner_text() and "uploaded video and key frames" in dialog.inner_text()
    shot(page, "recordings-delete-dialog")
    page.click("#delete-cancel")
    dialog.wait_for(state="hidden")
    assert api(server, f"/api/v1/recordings/{rid}")["id"] == rid
    assert uploads[0].is_file() and keyframes.is_dir()

    # confirmed: rows and files go
    page.locator(f'tr[data-id="{rid}"] button.delete').click()
    page.click("#delete-confirm")
    page.get_by_text("Deleted “single_face.mp4” and its files.").wait_for()
    row.wait_for(state="detached")
    assert not uploads[0].exists() and not keyframes.exists()
    try:
        api(server, f"/api/v1/recordings/{rid}")
        raise AssertionError("the recording is still there")
    except urllib.error.HTTPError as err:
        assert err.code == 404
    shot(page, "recordings-deleted")
