"""Teach it a site, in a real chromium against a real server and worker: faces of a site's recording
labelled by keyboard on the site's label page, the site adapted (a worker job), the recording
analysed again with the site's model from its page, and both analyses compared side by side.

The site's recording is made of 48 faces-dev photos (48 people, each seen for a second, in turn in
two far corners: one face track each). Its staff read faces their own way, the same way every time:
what the parent model reads as neutral or surprise they call sad (the other faces as the parent reads
them). Most of their labels come through the labels import API; five
are given on the page."""

from __future__ import annotations

import csv
import json
import urllib.parse
import urllib.request
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.labels import StaffLabel, to_csv
from app.pipeline.models import DEFAULT_MODEL
from tests.service.serve_process import multipart
from tests.web.conftest import Server, shot, wait_js
from tests.web.test_labels import api, wait_done

SITE = "Hall 2"
SITE_URL = urllib.parse.quote(SITE)
KEY = {e: str(i + 1) for i, e in enumerate(("angry", "disgust", "fear", "happy", "sad", "surprise", "neutral"))}
#: labels the page gives by keyboard; the rest of the site's faces are imported
ON_THE_PAGE = 5
#: faces-dev photos a label: mostly neutral, so the site's way of reading has much to change. With
#: 32 people (16/8/8) the default reader's adapter gained 5 points but was no better in 24% of
#: resamples of the people, and was rightly not registered; with 48 it gains 7, in none.
PEOPLE = {"neutral": 24, "happiness": 12, "sadness": 12}
#: how this site's staff read what the parent model reads
SITE_READING = {"neutral": "sad", "surprise": "sad"}


def site_video(path: Path, faces_dev: Path, fps: int = 3) -> Path:
    """The photos, one second each, in turn at the top left and the bottom right of the frame (too
    far apart for a track to jump): one person a photo, 3 frames a person, a blank frame between."""
    with (faces_dev / "labels.csv").open() as f:
        rows = list(csv.DictReader(f))
    images = [r["image"] for label, n in PEOPLE.items() for r in [r for r in rows if r["emotion"] == label][:n]]
    images = [images[(k * 13) % len(images)] for k in range(len(images))]  # the labels mixed along the video
    size, side = (640, 360), 120
    spots = [(10, 10), (size[0] - side - 10, size[1] - side - 10)]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, size)
    blank = np.full((size[1], size[0], 3), 90, np.uint8)
    for k, name in enumerate(images):
        frame = blank.copy()
        x, y = spots[k % 2]
        frame[y : y + side, x : x + side] = cv2.resize(cv2.imread(str(faces_dev / "images" / name)), (side, side))
        for _ in range(fps):
            out.write(frame)
        out.write(blank)
    out.release()
    return path


def site_label(suggestion: str) -> str:
    """This site's staff's label of a face the parent model reads as ``suggestion``."""
    return SITE_READING.get(suggestion, suggestion)


def send(server: Server, path: str, body: bytes, ctype: str = "application/json", method: str = "POST"):  # type: ignore[no-untyped-def]
    request = urllib.request.Request(server.url + path, data=body, method=method, headers={"Content-Type": ctype})
    with urllib.request.urlopen(request, timeout=30) as r:
        return json.loads(r.read())


def upload_to_site(server: Server, video: Path) -> int:
    body, ctype = multipart(video.name, video.read_bytes(), {"site": SITE})
    return int(send(server, "/api/v1/recordings", body, ctype)["id"])


def seed_labels(server: Server, rid: int, candidates: list[dict]) -> None:  # type: ignore[type-arg]
    """The site's staff's labels of these faces, imported as a file, as the recording page imports one."""
    labels = []
    for c in candidates:
        b = c["box"]
        labels.append(
            StaffLabel(
                "face", c["frame"], c["frame"], site_label(c["suggestion"]), (b["x"], b["y"], b["w"], b["h"]), "seed"
            )
        )
        labels.append(StaffLabel("frame", c["frame"], c["frame"], site_label(c["suggestion"]), None, "seed"))
    got = send(server, f"/api/v1/recordings/{rid}/labels/import", to_csv(labels).encode(), "text/csv")
    assert got["added"] == len(labels)


def faces_labelled(page) -> int:  # type: ignore[no-untyped-def]
    return int(page.locator("#label-total").inner_text().split()[0])


def test_label_adapt_reanalyse_compare(server: Server, page, tmp_path: Path, shared: Path) -> None:  # type: ignore[no-untyped-def]
    violations: list[str] = []  # the pages keep the dashboard's CSP (no inline script, no eval)
    page.on("console", lambda m: violations.append(m.text) if "Content Security Policy" in m.text else None)
    # the label page of a site no recording names says so, and names the sites there are
    response = page.goto(f"{server.url}/sites/Nowhere/label")
    assert response.status == 404
    assert "There is no site named “Nowhere”" in page.locator("#error").inner_text()
    assert "No recording names a site yet" in page.locator("#error").inner_text()
    video = site_video(tmp_path / "hall-2.mp4", shared / "data" / "faces-dev")
    rid = upload_to_site(server, video)
    page.goto(f"{server.url}/sites/Nowhere/label")
    assert page.locator(f"#error a[href='/sites/{SITE_URL}/label']").inner_text() == SITE
    wait_done(server, rid)
    picked = api(server, f"/api/v1/sites/{SITE_URL}/to-label?limit=500")["candidates"]
    assert len({c["person"] for c in picked}) == sum(PEOPLE.values()), picked  # one person a photo
    seed_labels(server, rid, picked[ON_THE_PAGE:])

    # the page shows the faces not labelled yet, the reader's suggestion under each
    page.goto(f"{server.url}/sites/{SITE_URL}/label")
    page.wait_for_selector("#faces li.face-card")
    assert page.locator("#keys-help").is_visible() and "Backspace" in page.locator("#keys-help").inner_text()
    wait_js(page, f"document.getElementById('label-total').textContent.startsWith('{len(picked) - ON_THE_PAGE} faces')")
    cards = page.locator("#faces li.face-card")
    assert cards.count() == ON_THE_PAGE
    page.fill("#label-author", "Ann")
    page.locator("#label-author").dispatch_event("change")
    cards.first.focus()

    # five faces by keyboard, each saved at once; the next face is chosen after each
    for n in range(ON_THE_PAGE):
        i = int(page.evaluate("document.activeElement.dataset.i"))
        assert i == n
        suggestion = page.evaluate("document.activeElement.dataset.suggestion")
        page.keyboard.press(KEY[site_label(suggestion)])
        wait_js(
            page, f"document.querySelector('#faces li[data-i=\"{n}\"]').dataset.label === '{site_label(suggestion)}'"
        )
    assert faces_labelled(page) == len(picked)
    # Backspace undoes the last; a valence key labels it again
    last = page.locator(f"#faces li[data-i='{ON_THE_PAGE - 1}']")
    given = last.get_attribute("data-label")
    page.keyboard.press("Backspace")
    wait_js(page, f"document.querySelector('#faces li[data-i=\"{ON_THE_PAGE - 1}\"]').dataset.label === ''")
    assert faces_labelled(page) == len(picked) - 1
    last.focus()
    page.keyboard.press(KEY[given])
    wait_js(page, f"document.querySelector('#faces li[data-i=\"{ON_THE_PAGE - 1}\"]').dataset.label === '{given}'")
    page.click("#load-more")  # every face the site's analyses found is labelled or shown
    wait_js(page, "document.getElementById('label-status').textContent.startsWith('No more faces to label')")
    stored = api(server, f"/api/v1/recordings/{rid}/labels")["data"]
    mine = [lab for lab in stored if lab["author"] == "Ann"]
    assert len(mine) == ON_THE_PAGE and {lab["kind"] for lab in mine} == {"face"}
    for c in picked[:ON_THE_PAGE]:
        box = c["box"]
        assert any(
            lab["frame_start"] == c["frame"] and lab["box"] == box and lab["label"] == site_label(c["suggestion"])
            for lab in mine
        )
    shot(page, "adapt-label-page")

    # adapt: progress, then the result; it reads this site better, so a model named after it is registered
    page.click("#adapt-start")
    wait_js(page, "document.getElementById('adapt-result').dataset.status === 'done'", timeout_s=120)
    assert page.locator("#adapt-result").get_attribute("data-won") == "true", page.locator("#adapt-result").inner_text()
    model = page.locator("#result-model").inner_text()
    assert model.startswith("site-")
    assert page.locator("#result-gain").inner_text().startswith("+")
    row = page.locator("#result-scores tr.headline td")
    parent_score, adapted_score = (float(t.rstrip("%")) for t in row.all_inner_texts())
    assert adapted_score > parent_score
    shot(page, "adapt-result")

    # re-analyse the recording with the site's model, from the recording's page
    before = api(server, f"/api/v1/recordings/{rid}/analyses?frame_emotions=false")["data"][0]["id"]
    page.goto(f"{server.url}/recordings/{rid}")
    page.wait_for_selector("#reanalyze-section:not([hidden])")
    assert page.locator(f"#re-model option[value='{model}']").count() == 1
    page.select_option("#re-model", model)
    page.click("#reanalyze button[type=submit]")
    done = f"r.status === 'done' && r.settings.model === '{model}'"
    wait_js(page, f"fetch('/api/v1/recordings/{rid}').then(r => r.json()).then(r => {done})", 120)
    after = api(server, f"/api/v1/recordings/{rid}/analyses?frame_emotions=false")["data"][0]["id"]
    assert after != before

    # both analyses side by side: shares, scenes, agreement with the staff labels
    # the label page lists the site's recordings with their model, and compares their two latest analyses
    page.goto(f"{server.url}/sites/{SITE_URL}/label")
    wait_js(page, f"document.getElementById('use-model').value === '{model}'")  # once the models are read
    row = page.locator(f"#site-recordings tr[data-id='{rid}']")
    assert row.locator("td.model").inner_text() == model
    row.locator("a.compare").click()
    page.wait_for_url(f"**/compare?a={rid}:{before}&b={rid}:{after}")
    page.wait_for_selector("#compare-result:not([hidden])")
    page.wait_for_selector("#summaries article[data-side=b] .compare-agreement .frame-accuracy")
    page.wait_for_selector("#summaries article[data-side=a] .compare-agreement .frame-accuracy")
    card_a, card_b = (page.locator(f"#summaries article[data-side={s}]") for s in "ab")
    assert model in card_b.inner_text() and model not in card_a.inner_text()
    agreement = {a["id"]: a for a in api(server, f"/api/v1/recordings/{rid}/agreement")["data"]}
    for card, aid in ((card_a, before), (card_b, after)):
        shown = card.locator(".frame-accuracy").inner_text()
        assert shown == f"{100 * agreement[aid]['accuracy']:.1f}%"
        assert card.locator("tr[data-valence=positive]").count() == 1  # its shares
    assert agreement[after]["accuracy"] > agreement[before]["accuracy"]  # the site's reading, learnt
    assert (
        "face-accuracy" in card_b.inner_html() and "scored only against the analysis shown now" in card_a.inner_text()
    )
    for s in "ab":
        assert page.locator(f"#scene-tables article[data-side={s}] tbody tr").count() >= 1
    shot(page, "adapt-compare")

    # the models page: the site's model with its parent and score; the site's default; removal
    page.goto(f"{server.url}/models")
    row = page.locator(f"#models tr[data-model='{model}']")
    row.wait_for()
    assert row.get_attribute("data-kind") == "adapted" and DEFAULT_MODEL in row.inner_text()
    assert f"{adapted_score:.1f}%" in row.locator(".score").inner_text()
    row.locator("button.use-default").click()
    wait_js(page, f"document.getElementById('status').textContent.includes('now reads with {model}')")
    assert next(s for s in api(server, "/api/v1/sites")["data"] if s["name"] == SITE)["model"] == model
    shot(page, "adapt-models")
    row.locator("button.remove").click()
    row.locator("button.confirm-remove").click()  # a site's default is not removed
    page.wait_for_selector("#error:not([hidden])")
    assert model in page.locator("#error").inner_text()
    page.select_option(f"select.site-default[data-site='{SITE}']", "")
    page.click(f"button.save-default[data-site='{SITE}']")
    wait_js(page, "document.getElementById('status').textContent.includes('standard model again')")
    row.locator("button.remove").click()
    row.locator("button.confirm-remove").click()
    page.wait_for_selector(f"#models tr[data-model='{model}']", state="detached")
    assert model not in {m["name"] for m in api(server, "/api/v1/models")["data"]}
    assert violations == []
