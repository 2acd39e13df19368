"""Labels from staff in a real chromium against a real server and worker: labelled by keyboard in
the inspector, stored (read back by REST), scored as `groupmood evaluate` scores them, and kept
through a re-analysis."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from tests.conftest import VIDEOS
from tests.service.serve_process import multipart
from tests.web.conftest import ROOT, Server, shot

VIDEO = VIDEOS / "single_face.mp4"  # 72 frames, one face


def api(server: Server, path: str):  # type: ignore[no-untyped-def]
    with urllib.request.urlopen(server.url + path, timeout=10) as r:
        return json.loads(r.read())


def upload(server: Server, path: Path) -> int:
    body, ctype = multipart(path.name, path.read_bytes())
    request = urllib.request.Request(server.url + "/api/v1/recordings", data=body, headers={"Content-Type": ctype})
    with urllib.request.urlopen(request, timeout=30) as r:
        return int(json.loads(r.read())["id"])


def wait_done(server: Server, rid: int) -> int:
    deadline = time.monotonic() + 120
    while (status := api(server, f"/api/v1/recordings/{rid}")["status"]) != "done":
        assert status in {"queued", "running"} and time.monotonic() < deadline, status
        time.sleep(0.3)
    return rid


def upload_and_wait(server: Server, path: Path) -> int:
    return wait_done(server, upload(server, path))


def open_labelling(server: Server, page, rid: int) -> int:  # type: ignore[no-untyped-def]
    """The recording page, ready to label; returns the frame the inspector shows."""
    page.goto(f"{server.url}/recordings/{rid}")
    page.wait_for_selector("#labels-section:not([hidden])")
    page.wait_for_function("() => document.getElementById('label-counter').textContent.startsWith('0 labels')")
    page.fill("#label-author", "Ann")
    page.locator("#label-author").dispatch_event("change")
    page.locator("#labels-title").click()  # the keys go to the page, not to the name field
    return int(page.locator("#frame-number").inner_text().split()[0])


def press(page, key: str, labels: int, frame: int | None = None) -> None:  # type: ignore[no-untyped-def]
    """Press a key and wait until the page holds ``labels`` labels (and shows ``frame``)."""
    page.keyboard.press(key)
    page.wait_for_function(f"() => document.getElementById('label-counter').textContent.startsWith('{labels} label')")
    if frame is not None:
        page.wait_for_function(f"() => document.getElementById('frame-number').textContent.startsWith('{frame} of')")


def evaluate_cli(video: Path, labels: Path) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "app.cli", "evaluate", str(video), str(labels), "--quiet"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_labelling_by_keyboard_stores_labels_scored_as_evaluate_scores(server: Server, page, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rid = upload_and_wait(server, VIDEO)
    n = open_labelling(server, page, rid)
    assert page.get_by_text("give a valence").is_visible()  # the key map is on the page
    press(page, "4", 1, n + 1)  # happy; the frame label moves on to the next frame
    press(page, "p", 2, n + 2)
    press(page, "n", 3, n + 3)
    press(page, "5", 4, n + 4)
    page.keyboard.press("s")  # the scene ...
    press(page, "u", 5)  # ... is neutral: every frame of it, but a frame's own label wins
    page.keyboard.press("g")  # the first face of frame n + 4
    page.wait_for_selector("#face-list li.picked")
    press(page, "1", 6)  # angry
    page.wait_for_selector(".label-box .tag")
    page.keyboard.press("f")
    press(page, "7", 7, n + 5)  # neutral, frame n + 4 ...
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(f"() => document.getElementById('frame-number').textContent.startsWith('{n + 4} of')")
    press(page, "Delete", 6)  # ... taken back

    stored = api(server, f"/api/v1/recordings/{rid}/labels")["data"]
    scenes = api(server, f"/api/v1/recordings/{rid}/scenes")["data"]
    scene = next(s for s in scenes if s["start_frame"] <= n + 4 <= s["end_frame"])
    face = api(server, f"/api/v1/recordings/{rid}/frames/{n + 4}")["faces"][0]
    assert [(s["kind"], s["frame_start"], s["frame_end"], s["label"], s["author"]) for s in stored] == [
        ("frame", n, n, "happy", "Ann"),
        ("frame", n + 1, n + 1, "positive", "Ann"),
        ("frame", n + 2, n + 2, "negative", "Ann"),
        ("frame", n + 3, n + 3, "sad", "Ann"),
        ("span", scene["start_frame"], scene["end_frame"], "neutral", "Ann"),
        ("face", n + 4, n + 4, "angry", "Ann"),
    ]
    assert all(abs(stored[-1]["box"][k] - face[k]) <= 0.5 for k in "xywh")  # the face's box, in whole pixels

    # the agreement table, and `groupmood evaluate` on the labels the page exports
    page.wait_for_selector(".agreement-card")
    shot(page, "timeline-labels")
    csv = tmp_path / "labels.csv"
    with urllib.request.urlopen(server.url + page.locator("#labels-csv").get_attribute("href"), timeout=10) as r:
        csv.write_bytes(r.read())
    out = evaluate_cli(VIDEO, csv)
    card = page.locator(".agreement-card").first
    correct, labelled = map(int, re.search(r"per-frame accuracy: [\d.]+% \((\d+)/(\d+)\)", out).groups())
    assert card.locator(".kv").nth(1).inner_text() == f"of {labelled} labelled frames agree ({correct})"
    said = ["positive", "neutral", "negative", "none"]
    for truth in ("positive", "neutral", "negative"):
        row = re.search(rf"^\s*{truth}((?:\s+\d+){{4}})\s*$", out, re.M).group(1).split()
        cells = [card.locator(f"td[data-truth={truth}][data-said={s}]").inner_text() for s in said]
        assert cells == row, truth
    for line in re.findall(r"^\s*(\d+)\s+\d+-\d+\s+\S+\s+\S+\s+(.*)$", out, re.M):
        number, accuracy = line
        shown = card.locator(f".scene-scores tr[data-scene='{number}'] td.accuracy").inner_text()
        assert shown.split()[-1] == (accuracy.split()[-1] if accuracy != "-" else "–")
    assert labelled == len(set(range(scene["start_frame"], scene["end_frame"] + 1)) | {n, n + 1, n + 2, n + 3})


def test_labels_survive_a_reanalysis_and_both_analyses_are_scored(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    rid = upload_and_wait(server, VIDEO)
    n = open_labelling(server, page, rid)
    press(page, "4", 1, n + 1)
    page.keyboard.press("Shift+Digit1")  # face 1 of frame n + 1
    page.wait_for_selector(".label-box.picked")
    press(page, "2", 2)  # disgust
    before = api(server, f"/api/v1/recordings/{rid}/labels")["data"]

    page.fill("#re-beta", "20")
    page.fill("#re-smooth", "0")
    page.click("#reanalyze button[type=submit]")
    page.wait_for_function("() => document.querySelectorAll('.agreement-card').length === 2", timeout=120_000)
    assert api(server, f"/api/v1/recordings/{rid}/labels")["data"] == before  # the same labels, untouched
    got = api(server, f"/api/v1/recordings/{rid}/agreement")
    assert [a["frames_labelled"] for a in got["data"]] == [1, 1]
    assert [a["settings"]["beta"] for a in got["data"]] == [20, 10] and got["data"][0]["current"]
    assert got["faces"]["labelled"] == 1 and got["faces"]["matched"] == 1  # the face found again, by overlap
    assert page.locator(".agreement-card h3").all_inner_texts() == [
        f"Analysis {got['data'][0]['id']} (shown)",
        f"Analysis {got['data'][1]['id']}",
    ]
    # the new analysis' inspector shows the face label on its face
    page.wait_for_function(f"() => document.getElementById('label-current').dataset.frame === '{n}'")
    page.locator("#labels-title").click()
    page.keyboard.press("ArrowRight")
    page.wait_for_function(
        f"() => document.getElementById('label-current').dataset.frame === '{n + 1}'", timeout=60_000
    )
    page.wait_for_function("() => document.querySelector('.label-box:not(.lost) .tag')?.textContent === 'disgust'")
    assert " ".join(page.locator("#label-current").text_content().split()).endswith("· face 1: disgust")
    shot(page, "timeline-labels-reanalysed")
