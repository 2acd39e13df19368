"""The compare page in a real chromium: two recordings, each analysed by the real worker, side by
side on one time axis, their shares and scenes as their analyses say."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

from tests.conftest import VIDEOS
from tests.web.conftest import Server, shot
from tests.web.test_labels import api, upload, wait_done


def test_compare_page_shows_both(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    a = upload(server, VIDEOS / "single_face.mp4")  # 72 frames at 30 fps, a face throughout
    b = upload(server, VIDEOS / "no_face.mp4")  # 98 frames at 23.7 fps, nobody
    wait_done(server, a), wait_done(server, b)
    page.goto(f"{server.url}/compare?a={a}&b={b}")
    page.wait_for_selector("#compare-result:not([hidden])")
    page.wait_for_function("() => document.getElementById('strips').data !== undefined")

    for side, rid in (("a", a), ("b", b)):
        analysis = api(server, f"/api/v1/recordings/{rid}/analyses")["data"][0]
        card = page.locator(f"#summaries article[data-side={side}]")
        title = api(server, f"/api/v1/recordings/{rid}")["title"]
        assert card.locator("h3 a").inner_text() == title
        assert f"analysis {analysis['id']} (the one shown)" in card.inner_text()
        frames = analysis["frame_emotions"]
        for valence in ("positive", "neutral", "negative"):
            cells = card.locator(f"tr[data-valence={valence}] td").all_inner_texts()
            assert cells[1] == str(frames.count(valence)), (side, valence)
        assert card.locator("tr[data-valence=none] td").nth(1).inner_text() == str(frames.count(None))
        rows = page.locator(f"#scene-tables article[data-side={side}] tbody tr")
        assert rows.count() == len(analysis["scenes"])
    assert page.locator("#summaries article[data-side=b] tr[data-valence=none] td").nth(2).inner_text() == (
        "100.0% of all frames"
    )
    # the analyses shown now keep their faces and people: A's label shares, and its interval over one person
    assert "Faces read (" in page.locator("#summaries article[data-side=a] .label-shares").inner_text()
    assert "(1 person)" in page.locator("#summaries article[data-side=a] thead").text_content()

    # one axis in seconds: A's strip ends at 72 / 30 s, B's at 98 / 23.7 s; four rows, A above B
    traces = page.evaluate("document.getElementById('strips').data.map(t => [t.type, t.y[0]])")
    assert traces == [["bar", "A scenes"], ["heatmap", "A valence"], ["heatmap", "B valence"], ["bar", "B scenes"]]
    assert page.locator("#strips").get_attribute("data-axis") == "s"
    strip_a = page.evaluate("(() => { const t = document.getElementById('strips').data[1]; return [t.x, t.z[0]]; })()")
    painted = [x for x, z in zip(*strip_a, strict=True) if z is not None]
    assert painted and max(painted) <= 72 / 30 + 0.1 and min(painted) < 0.1
    assert {z for z in strip_a[1] if z is not None} <= {0, 1, 2, 3}
    strip_b = page.evaluate("document.getElementById('strips').data[2].z[0]")
    assert set(strip_b) == {0}  # no face all along (code 0, drawn in the no-face colour); B is the longer
    shot(page, "compare")

    # two analyses of one recording are named as REC:ANALYSIS; a wrong name says what to give
    analysis = api(server, f"/api/v1/recordings/{a}/analyses")["data"][0]["id"]
    page.goto(f"{server.url}/compare?a={a}:{analysis}&b={a}")
    page.wait_for_selector("#compare-result:not([hidden])")
    assert page.locator("#summaries article").count() == 2
    page.goto(f"{server.url}/compare?a={a}&b=../etc")
    assert "Name each side by id" in page.locator("#error").inner_text()
    try:
        urllib.request.urlopen(f"{server.url}/api/v1/compare?a={a}&b={a}:999999", timeout=10)
        raise AssertionError("a missing analysis was not refused")
    except urllib.error.HTTPError as exc:
        assert exc.code == 404 and "has no analysis 999999" in json.loads(exc.read())["detail"]
