"""The timeline of a truncated recording shows a warning, not a silent `done`."""

from __future__ import annotations

from pathlib import Path

from tests.service.test_decode_report import truncated_copy
from tests.web.conftest import Server, shot


def test_the_timeline_of_a_truncated_video_warns(server: Server, page, shared: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    page.goto(server.url + "/")
    page.set_input_files("#file", str(truncated_copy(tmp_path)))
    page.click("#upload-button")
    page.wait_for_function("document.querySelector('tr[data-status]')?.dataset.status === 'done'", timeout=180_000)
    page.locator("tr[data-status] a").first.click()
    warning = page.locator("#decode-warning")
    warning.wait_for(state="visible", timeout=30_000)
    text = warning.inner_text()
    assert "not read whole" in text and "of the 472 frames the file announces could be decoded" in text
    shot(page, "timeline-truncated")
