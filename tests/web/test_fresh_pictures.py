"""After a re-analysis the page shows the new analysis' pictures, not the browser's cached ones."""

from __future__ import annotations

import json
import urllib.request

from tests.conftest import VIDEOS
from tests.web.conftest import Server, shot, wait_js

#: a digest of a picture's pixels as this browser decodes it: the <img> shown, or a fresh download
PIXELS = """async (what) => {
  let source = what === "shown" ? document.getElementById("frame-image") : null;
  if (!source) {
    const blob = await (await fetch(what, { cache: "no-store" })).blob();
    source = await createImageBitmap(blob);
  }
  const c = document.createElement("canvas");  // the picture's own size, not the size it is shown at
  c.width = source.naturalWidth || source.width; c.height = source.naturalHeight || source.height;
  const ctx = c.getContext("2d"); ctx.drawImage(source, 0, 0);
  const data = ctx.getImageData(0, 0, c.width, c.height).data;
  const digest = await crypto.subtle.digest("SHA-256", data);
  return Array.from(new Uint8Array(digest)).map((b) => b.toString(16).padStart(2, "0")).join("");
}"""


def upload(server: Server, name: str, **fields: str) -> int:
    boundary = "b0undary"
    parts = [f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n' for k, v in fields.items()]
    head = (
        "".join(parts) + f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{name}"\r\n'
        "Content-Type: video/mp4\r\n\r\n"
    ).encode()
    body = head + (VIDEOS / name).read_bytes() + f"\r\n--{boundary}--\r\n".encode()
    req = urllib.request.Request(
        server.url + "/api/v1/recordings",
        data=body,
        method="POST",
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
    )
    with urllib.request.urlopen(req, timeout=30) as r:
        return int(json.loads(r.read())["id"])


def test_the_inspector_shows_the_new_analysis_after_a_reanalysis(server: Server, page) -> None:  # type: ignore[no-untyped-def]
    rid = upload(server, "single_face.mp4", model="minixception")  # YuNet faces, one small network: quick
    page.goto(f"{server.url}/recordings/{rid}")
    page.wait_for_selector(".scene-card", timeout=90_000)
    wait_js(
        page,
        "document.getElementById('frame-image').complete && document.getElementById('frame-image').naturalWidth > 0",
    )
    number = int(page.locator("#frame-number").inner_text().split()[0])
    before = page.evaluate(PIXELS, "shown")
    first_src = page.locator("#frame-image").get_attribute("src")
    keyframe_before = page.locator(".scene-card img").first.get_attribute("src")

    page.select_option("#re-method", "paper")  # Viola-Jones: other boxes
    page.click("#reanalyze button[type=submit]")
    page.wait_for_selector("#compare-box:not([hidden])", timeout=90_000)  # the second analysis is shown
    page.evaluate(
        f"(() => {{ const s = document.getElementById('frame-slider'); s.value = '{number}'; "
        "s.dispatchEvent(new Event('input')); })()"
    )
    wait_js(
        page,
        f"document.getElementById('frame-number').textContent.startsWith('{number} of') && "
        f"document.getElementById('frame-image').getAttribute('src') !== {json.dumps(first_src)} && "
        "document.getElementById('frame-image').complete && document.getElementById('frame-image').naturalWidth > 0",
    )
    shown = page.evaluate(PIXELS, "shown")
    current = page.evaluate(PIXELS, f"/api/v1/recordings/{rid}/frames/{number}.jpg?fresh=1")
    assert shown == current  # the picture of the analysis the page now describes
    assert shown != before  # and it is not the first analysis' picture (other boxes)
    assert page.locator(".scene-card img").first.get_attribute("src") != keyframe_before
    shot(page, "timeline-after-reanalysis")
