"""The dashboard in a real headless chromium, against a real server and worker."""

from __future__ import annotations

import json
import threading
import time
import urllib.request
from pathlib import Path

import cv2

from app.pipeline.models import CHOICES, DEFAULT_MODEL
from tests.conftest import VIDEOS
from tests.web.conftest import Server, shot, wait_js


def api(server: Server, path: str):  # type: ignore[no-untyped-def]
    with urllib.request.urlopen(server.url + path, timeout=10) as r:
        return json.loads(r.read())


def test_empty_state(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    page.goto(server.url + "/")
    page.get_by_text("No recordings yet").wait_for()
    shot(page, "recordings-empty")
    page.goto(server.url + "/history")
    page.get_by_text("No scenes yet").wait_for()
    page.goto(server.url + "/recordings/42")
    page.get_by_text("There is no recording 42").wait_for()


def test_upload_through_the_page_then_timeline(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    page.goto(server.url + "/")
    # the model list is the engine's, the default first (then any registered ones)
    listed = page.locator("#model option").evaluate_all("os => os.map(o => o.value)")
    assert listed[: len(CHOICES) + 1] == ["", *CHOICES]
    page.set_input_files("#file", str(VIDEOS / "WolfgangLanger_Pexels.mp4"))
    page.fill("#site", "Museum - Hall 2")
    page.fill("#beta", "10")
    page.click("#upload-button")
    page.locator("#analysis-status a").wait_for(timeout=30_000)  # the analysis step, with a link to the timeline
    row = page.locator("tr[data-status]").first
    wait_js(
        page,
        "document.querySelector('tr[data-status]')?.dataset.status === 'running' || "
        "document.querySelector('tr[data-status]')?.dataset.status === 'done'",
        60,
    )
    shot(page, "recordings-running")
    wait_js(page, "document.querySelector('tr[data-status]')?.dataset.status === 'done'", 180)
    assert row.locator(".mood .badge").inner_text() in {"positive", "neutral", "negative", "mixed"}
    shot(page, "recordings-done")

    rid = int(row.get_attribute("data-id"))
    scenes = api(server, f"/api/v1/recordings/{rid}/scenes")["data"]
    frames = api(server, f"/api/v1/recordings/{rid}/frames")["data"]
    row.locator("a").click()
    page.wait_for_selector(".scene-card")
    wait_js(page, "document.getElementById('timeline').data !== undefined")
    assert page.locator(".scene-card").count() == len(scenes)
    strip = page.evaluate("document.getElementById('timeline').data.find(t => t.type === 'heatmap').z[0]")
    code = {"negative": 0, "neutral": 1, "positive": 2}
    assert strip == [code.get(f["emotion"]) for f in frames]  # one cell per frame, as the API says
    bands = page.evaluate("document.getElementById('timeline').data.find(t => t.type === 'bar').customdata")
    assert bands == [s["number"] for s in scenes]
    video = api(server, f"/api/v1/recordings/{rid}")
    # the clip is 225 sad and 247 happy frames: shown mixed, its shares beside the label
    told = "mixed" if video["shares"]["mixed"] else video["emotion"]
    assert page.locator("#video-emotion .badge").inner_text() == told
    pct = " · ".join(f"{round(video['shares']['percent'][v])}% {v}" for v in ("positive", "neutral", "negative"))
    assert page.locator("#video-emotion .pct").inner_text() == pct
    shot(page, "timeline")

    # the frame inspector: click the timeline, the frame and its faces appear
    plot_area = page.locator("#timeline .nsewdrag").nth(1)  # the face-size subplot
    plot_area.scroll_into_view_if_needed()
    box = plot_area.bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5)
    page.mouse.click(box["x"] + box["width"] * 0.5, box["y"] + box["height"] * 0.5)
    wait_js(page, "document.getElementById('frame-number').textContent.startsWith('1 of') === false")
    number = int(page.locator("#frame-number").inner_text().split()[0])
    assert 150 < number < 330
    wait_js(page, "document.getElementById('frame-image').naturalWidth > 0")
    assert page.locator("#face-list li").count() == max(1, len(frames[number - 1]["faces"]))
    page.keyboard.press("ArrowRight")
    assert page.locator("#frame-number").inner_text().startswith(f"{number + 1} of")
    shot(page, "timeline-inspector")

    page.goto(server.url + "/history")
    page.wait_for_selector("#rows tr")
    assert page.locator("#rows tr").count() == len(scenes)
    shot(page, "history")


def test_failed_job_shows_its_reason(server: Server, page, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    broken = tmp_path / "broken.mp4"
    broken.write_bytes((VIDEOS / "single_face.mp4").read_bytes()[:4096])
    page.goto(server.url + "/")
    page.set_input_files("#file", str(broken))
    page.click("#upload-button")
    wait_js(page, "document.querySelector('tr[data-status]')?.dataset.status === 'failed'", 60)
    page.locator("tr[data-status] a").click()
    page.get_by_text("The analysis failed").wait_for()
    assert "looks cut short" in page.locator("#state").inner_text()  # a truncated MP4 says so
    shot(page, "timeline-failed")


def test_upload_of_a_non_video_says_why(server: Server, page, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    text = tmp_path / "notes.mp4"
    text.write_text("not a video\n" * 20)
    page.goto(server.url + "/")
    page.set_input_files("#file", str(text))
    page.click("#upload-button")
    page.get_by_text("is not a video").wait_for()
    assert page.locator("#upload-error").is_visible()


def test_live_page_follows_a_stream(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    from websockets.sync.client import connect

    cap = cv2.VideoCapture(str(VIDEOS / "face_noface.mov"))
    jpegs = []
    while len(jpegs) < 120:
        ok, image = cap.read()
        if not ok:
            break
        jpegs.append(cv2.imencode(".jpg", image)[1].tobytes())
    cap.release()
    stop = threading.Event()
    answers: list[dict] = []  # type: ignore[type-arg]

    def robot() -> None:
        with connect(server.url.replace("http", "ws") + "/api/v1/stream") as ws:
            ws.send(json.dumps({"site": "Conference", "robot": "pepper", "fps": 10}))
            ws.recv()
            for jpeg in jpegs:
                if stop.is_set():
                    break
                ws.send(jpeg)
                answers.append(json.loads(ws.recv()))
                time.sleep(0.08)
            ws.send("end")
            ws.recv()

    thread = threading.Thread(target=robot, daemon=True)
    thread.start()
    try:
        page.goto(server.url + "/live")
        wait_js(page, "document.getElementById('stats').textContent.startsWith('frame')", 30)
        wait_js(page, "document.getElementById('frame').width > 640", 10)  # 960x540 frames drawn
        assert "Scene" in page.locator("#scene").inner_text()
        shot(page, "live")
    finally:
        stop.set()
        thread.join(60)
    assert answers and answers[0]["type"] == "frame"


def test_tablet_layout_has_no_horizontal_scroll(server: Server, browser) -> None:  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 800, "height": 1100})
    page = context.new_page()
    page.goto(server.url + "/")
    page.get_by_text("No recordings yet").wait_for()
    assert page.evaluate("document.documentElement.scrollWidth <= window.innerWidth + 1")
    shot(page, "recordings-tablet")
    context.close()


def test_reanalyse_from_the_page_and_compare_two_analyses(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    import urllib.request as rq

    boundary = "b0undary"
    body = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="single_face.mp4"\r\n'
            "Content-Type: video/mp4\r\n\r\n"
        ).encode()
        + (VIDEOS / "single_face.mp4").read_bytes()
        + f"\r\n--{boundary}--\r\n".encode()
    )
    req = rq.Request(
        server.url + "/api/v1/recordings",
        data=body,
        method="POST",
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
    )
    with rq.urlopen(req, timeout=30) as r:
        rid = json.loads(r.read())["id"]
    page.goto(f"{server.url}/recordings/{rid}")
    page.wait_for_selector(".scene-card", timeout=90_000)
    assert page.locator("#compare-box").is_hidden()  # one analysis: nothing to compare yet
    page.fill("#re-beta", "3")
    page.select_option("#re-model", "minixception")
    page.fill("#re-smooth", "0")
    page.click("#reanalyze button[type=submit]")
    page.wait_for_selector("#compare-box:not([hidden])", timeout=90_000)
    options = page.locator("#compare option").all_inner_texts()
    assert len(options) == 2 and "β=10" in options[1] and DEFAULT_MODEL in options[1]
    assert "smoothing 2 s" in options[1] and "no smoothing" in page.locator("#facts").inner_text()
    page.select_option("#compare", index=1)
    wait_js(page, "document.getElementById('timeline').data.some(t => t.y && t.y[0] === 'earlier valence')")
    earlier = page.evaluate(
        "document.getElementById('timeline').data.find(t => t.y && t.y[0] === 'earlier valence').z[0]"
    )
    analyses = api(server, f"/api/v1/recordings/{rid}/analyses")["data"]
    code = {"negative": 0, "neutral": 1, "positive": 2}
    assert earlier == [code.get(e) for e in analyses[1]["frame_emotions"]]
    assert analyses[0]["settings"]["beta"] == 3 and analyses[0]["settings"]["model"] == "minixception"
    assert analyses[0]["settings"]["smooth_tau_s"] == 0.0
    shot(page, "timeline-compare")
