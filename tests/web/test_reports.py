"""Reports: the page prints to PDF with its pictures in chromium, the CLI's file needs no network,
and the caveats say what a reader must know."""

from __future__ import annotations

import re
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from app.report.facts import Meta, recording_facts
from tests.web.conftest import ROOT, Server, shot, wait_js
from tests.web.test_fresh_pictures import upload


def wait_done(server: Server, rid: int) -> dict:  # type: ignore[type-arg]
    from tests.web.test_dashboard import api

    deadline = time.monotonic() + 150
    while (rec := api(server, f"/api/v1/recordings/{rid}"))["status"] != "done":
        assert rec["status"] in {"queued", "running"} and time.monotonic() < deadline, rec
        time.sleep(1)
    return rec


def test_a_report_prints_with_its_pictures_and_its_file_is_self_contained(server: Server, page, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rid = upload(server, "single_face.mp4", model="minixception", site="Museum")
    wait_done(server, rid)
    page.goto(f"{server.url}/recordings/{rid}/report")
    wait_js(page, "[...document.images].every((i) => i.complete && i.naturalWidth > 0)")
    assert page.locator("img").count() == 2  # the timeline and scene 1's key frame
    assert page.locator(".scene").count() == 1 and page.locator("h2", has_text="Caveats").count() == 1
    assert "Only 1 person seen" in page.locator(".caveats").inner_text()
    shot(page, "report-recording")
    pdf = page.pdf(format="A4", print_background=True)
    assert pdf.startswith(b"%PDF")
    assert len(re.findall(rb"/Subtype\s*/Image", pdf)) >= 2  # both pictures are in the printed document
    assert len(re.findall(rb"/Type\s*/Page\b", pdf)) >= 1

    out = tmp_path / "report.html"
    cli = [sys.executable, "-m", "app.cli", "report", str(rid), "--data", str(server.data), "--out", str(out)]
    proc = subprocess.run(cli, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    html = out.read_text()
    assert "http://" not in html and "https://" not in html  # nothing to fetch: no server, no network
    assert "<script" not in html and "<link" not in html
    sources = re.findall(r'<img[^>]* src="([^"]*)"', html)
    assert len(sources) == 2 and all(s.startswith("data:image/") for s in sources)

    site = tmp_path / "site.html"
    cli = [
        sys.executable,
        "-m",
        "app.cli",
        "report",
        "--site",
        "Museum",
        "--data",
        str(server.data),
        "--out",
        str(site),
    ]
    proc = subprocess.run(cli, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "single_face.mp4" in site.read_text() and "https://" not in site.read_text()
    # an analysis document made elsewhere (analyze --json writes the same one), no database
    document = tmp_path / "analysis.json"
    with urllib.request.urlopen(f"{server.url}/api/v1/recordings/{rid}/export.json", timeout=30) as r:
        document.write_bytes(r.read())
    cli = [sys.executable, "-m", "app.cli", "report", "--json", str(document), "--title", "Offline", "--out", str(out)]
    proc = subprocess.run(cli, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    html = out.read_text()
    assert "<h1>Offline</h1>" in html and "https://" not in html and html.count('src="data:image/png') == 1

    page.goto(f"{server.url}/reports/site?site=Museum")
    assert page.locator(".recordings tbody tr").count() == 1
    page.goto(f"{server.url}/reports/site?site=Nowhere")
    assert "there is no site" in page.content()


def test_the_caveats_of_a_truncated_unsure_recording() -> None:
    face = {"x": 0, "y": 0, "w": 40, "h": 40, "label": "sad", "valence": "negative", "probs": {}}
    frames = [{"number": 1, "emotion": None, "confidence": None, "faces": []}]
    frames += [{"number": n, "emotion": "negative", "confidence": 0.4, "faces": [face]} for n in (2, 3)]
    doc = {
        "source": {"frames": 3, "expected_frames": 472, "fps": 30.0},
        "settings": {"method": "default"},
        "frames": frames,
        "scenes": [{"number": 1, "start_frame": 1, "end_frame": 3, "emotion": "negative", "low_confidence": True}],
        "video": {"emotion": "negative", "low_confidence": True, "confidence": 0.4, "shares": {}},
        "people": [],
    }
    caveats = " ".join(recording_facts(doc, Meta(title="t")).caveats)
    assert "not read whole" in caveats and "only 3 of the 472 frames" in caveats
    assert "1 of 3 frames (33%) show no face" in caveats
    assert "2 frames were read with low confidence" in caveats and "Scene 1: read with low confidence" in caveats
