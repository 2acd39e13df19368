"""A ROS bag uploaded through the dashboard, with and without its image topic."""

from __future__ import annotations

import json
import urllib.request
from pathlib import Path

from tests.bags import video_frames, write_bag
from tests.web.conftest import Server, shot

TOPIC = "/pepper/camera/front/image_raw"


def test_upload_a_bag_with_its_topic(server: Server, page, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(tmp_path / "visit.bag", video_frames(limit=10), extra_topics=[("/camera/depth", "image")])
    page.goto(server.url + "/")
    assert ".bag" in (page.get_attribute("#file", "accept") or "")
    page.set_input_files("#file", str(bag))
    page.click("#upload-button")
    page.wait_for_function("document.querySelector('tr[data-status]')?.dataset.status === 'failed'", timeout=90_000)
    page.locator("tr[data-status] a").click()
    page.get_by_text("The analysis failed").wait_for()
    assert "choose one with --topic" in page.locator("#state").inner_text()

    page.goto(server.url + "/")
    page.set_input_files("#file", str(bag))
    page.fill("#topic", TOPIC)
    page.click("#upload-button")
    page.locator("#analysis-status a").wait_for(timeout=30_000)  # uploaded: the analysis step links its timeline
    page.wait_for_function(
        "[...document.querySelectorAll('tr[data-status]')].some(r => r.dataset.status === 'done')", timeout=120_000
    )
    shot(page, "recordings-bag")
    done = page.locator("tr[data-status='done']").first
    with urllib.request.urlopen(f"{server.url}/api/v1/recordings/{done.get_attribute('data-id')}", timeout=10) as r:
        rec = json.loads(r.read())
    assert rec["frames"] == 10 and rec["settings"]["topic"] == TOPIC
