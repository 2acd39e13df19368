"""The camera page streams chromium's (fake) camera and draws each answer's boxes, as the Live page."""

from __future__ import annotations

import contextlib
from pathlib import Path

import cv2

from tests.conftest import VIDEOS
from tests.web.conftest import ARGS, CHROMIUM, Server, shot, wait_js

#: how many pixels of the frame canvas are drawn exactly in one of the three valence colours
COLOURED = """() => {
  const c = document.getElementById('frame');
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const rgb = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));
  const want = ['positive', 'neutral', 'negative'].map((v) => rgb(GM.COLORS[v]));
  let n = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (want.some(([r, g, b]) => d[i] === r && d[i + 1] === g && d[i + 2] === b)) n++;
  }
  return n;
}"""


def y4m(video: Path, out: Path, frames: int = 40) -> Path:
    """The first frames of a video as a .y4m file, the format chromium's fake camera plays (in a loop)."""
    cap = cv2.VideoCapture(str(video))
    ok, image = cap.read()
    h, w = image.shape[:2]
    with out.open("wb") as f:
        f.write(f"YUV4MPEG2 W{w} H{h} F10:1 Ip A1:1 C420jpeg\n".encode())
        for _ in range(frames):
            if not ok:
                break
            f.write(b"FRAME\n" + cv2.cvtColor(image, cv2.COLOR_BGR2YUV_I420).tobytes())
            ok, image = cap.read()
    cap.release()
    return out


def test_the_camera_page_draws_boxes(server: Server, browser, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    clip = y4m(VIDEOS / "WolfgangLanger_Pexels.mp4", tmp_path / "camera.y4m")
    camera = ["--use-fake-device-for-media-stream", "--use-fake-ui-for-media-stream"]
    # a browser of its own (the camera is a launch option), from the session's Playwright (one per process)
    with contextlib.closing(
        browser.browser_type.launch(
            executable_path=CHROMIUM, args=[*ARGS, *camera, f"--use-file-for-fake-video-capture={clip}"]
        )
    ) as browser:
        page = browser.new_page(viewport={"width": 1366, "height": 800})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(server.url + "/live/camera")
        page.fill("#fps", "5")
        page.click("#start")
        wait_js(page, "Number(document.getElementById('frame').dataset.faces) > 0", 60)
        assert page.locator("#stats").inner_text().startswith("frame ")
        assert "Scene" in page.locator("#scene").inner_text()
        assert page.locator("#frame-emotion .badge").count() == 1
        # the box is drawn in its valence's colour, as on the Live page: some pixels of that colour
        coloured = page.evaluate(COLOURED)
        assert coloured > 200
        assert page.locator("#frame").evaluate("c => c.width") == 640
        shot(page, "camera")
        page.click("#stop")
    assert errors == []
