"""Hostile input against a real `groupmood serve` over real sockets: every malformed request is a
4xx JSON error that names the problem, never a 500 or a reset, and the service is healthy after."""

from __future__ import annotations

import json
import socket
import struct
import time
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from app.api.deps import MAX_INT
from tests.service.serve_process import ServeProcess, multipart

BIG = 2**63  # one more than SQLite's largest integer (PostgreSQL's INTEGER ends at 2**31 - 1)
MP4_HEAD = b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 500


@pytest.fixture(scope="module")
def serve(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServeProcess]:
    s = ServeProcess(tmp_path_factory.mktemp("hostile") / "data", GROUPMOOD_BODY_TIMEOUT_S="1.5").start()
    yield s
    s.stop()


def _leftovers(serve: ServeProcess) -> list[str]:
    return sorted(p.name for p in (serve.data / "uploads").glob(".upload-*"))


def _healthy(serve: ServeProcess) -> None:
    status, body = serve.get("/api/v1/health")
    assert status == 200 and body["status"] == "ok", body
    assert _leftovers(serve) == []


def _post(serve: ServeProcess, body: bytes, content_type: str) -> tuple[int, Any]:
    return serve.request("POST", "/api/v1/recordings", body, {"Content-Type": content_type})


B = "gmboundary1234"
PART = f'--{B}\r\nContent-Disposition: form-data; name="file"; filename="v.mp4"\r\n\r\n'.encode()

MALFORMED = {
    "a 5,000-character file name": (
        f'--{B}\r\nContent-Disposition: form-data; name="file"; filename="{"a" * 5000}.mp4"\r\n\r\n'.encode()
        + MP4_HEAD
        + f"\r\n--{B}--\r\n".encode(),
        B,
        "part header",
    ),
    "a 300-character file name fits, 301 does not": (
        f'--{B}\r\nContent-Disposition: form-data; name="file"; filename="{"a" * 301}"\r\n\r\n'.encode()
        + MP4_HEAD
        + f"\r\n--{B}--\r\n".encode(),
        B,
        "file name is longer than 300 characters",
    ),
    "garbage after the boundary": (f"--{B}garbage!\r\n".encode() + PART[len(B) + 4 :] + MP4_HEAD, B, "malformed"),
    "a boundary line without CRLF": (f"--{B}Content-Disposition: x\n\n".encode() + MP4_HEAD, B, "malformed"),
    "a part header without CRLF": (
        f'--{B}\r\nContent-Disposition: form-data; name="file"\n\n'.encode() + MP4_HEAD,
        B,
        "malformed",
    ),
    "a boundary over 70 characters": (PART.replace(B.encode(), b"x" * 71) + MP4_HEAD, "x" * 71, "1 to 70 characters"),
    "no closing boundary": (PART + MP4_HEAD, B, "without its closing boundary"),
    "not a multipart body at all": (b"\x00\xff" * 100, B, "malformed"),
}


@pytest.mark.parametrize("case", list(MALFORMED), ids=list(MALFORMED))
def test_a_malformed_multipart_body_is_a_400_that_says_what_is_wrong(serve: ServeProcess, case: str) -> None:
    body, boundary, words = MALFORMED[case]
    status, answer = _post(serve, body, f"multipart/form-data; boundary={boundary}")
    assert status == 400, answer
    assert answer["detail"].startswith("malformed multipart body: ")
    assert words in answer["detail"]
    _healthy(serve)


def test_garbage_after_the_closing_boundary_is_ignored_and_a_good_upload_still_works(serve: ServeProcess) -> None:
    body, ctype = multipart("clip.mp4", MP4_HEAD)
    status, answer = _post(serve, body + b"trailing garbage \x00\xff", ctype)
    assert status == 201, answer
    assert serve.request("DELETE", f"/api/v1/recordings/{answer['id']}")[0] in (204, 409)


def test_a_stalled_upload_is_cut_with_408_and_its_temp_file_removed(serve: ServeProcess) -> None:
    head = (
        f"POST /api/v1/recordings HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 1000000\r\n"
        f"Content-Type: multipart/form-data; boundary={B}\r\n\r\n"
    ).encode()
    with socket.create_connection(("127.0.0.1", serve.port), timeout=30) as sock:
        sock.sendall(head + PART + MP4_HEAD)  # then nothing more: the client stalls mid-body
        deadline = time.monotonic() + 0.8
        while not _leftovers(serve):  # the temp file exists while the body is being read
            assert time.monotonic() < deadline, "no temp file while the upload was in progress"
            time.sleep(0.02)
        response = _read_response(sock)
    assert response.startswith(b"HTTP/1.1 408 "), response[:200]
    detail = json.loads(response.split(b"\r\n\r\n", 1)[1])["detail"]
    assert "the upload stalled: no data for 1.5 s" in detail
    _healthy(serve)


def _read_response(sock: socket.socket) -> bytes:
    data = b""
    while True:
        chunk = sock.recv(65536)
        if not chunk:
            return data
        data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        length = next(
            (int(h.split(b":")[1]) for h in head.split(b"\r\n") if h.lower().startswith(b"content-length")), None
        )
        if length is not None and len(body) >= length:
            return data


INTEGERS = [
    f"/api/v1/recordings/{BIG}",
    f"/api/v1/recordings/{BIG}/frames",
    f"/api/v1/recordings/{BIG}/scenes",
    f"/api/v1/recordings/{BIG}/analyses",
    f"/api/v1/recordings/{BIG}/export.json",
    f"/api/v1/recordings/1/frames?start={BIG}",
    f"/api/v1/recordings/1/frames?end={BIG}",
    f"/api/v1/recordings/1/frames/{BIG}.jpg",
    f"/api/v1/recordings/1/scenes/{BIG}/keyframe.jpg",
    f"/api/v1/recordings?offset={BIG}",
    f"/api/v1/scenes?offset={BIG}",
    f"/api/v1/recordings/{'9' * 5000}",
]


@pytest.mark.parametrize("path", INTEGERS)
def test_integers_beyond_64_bits_are_422_not_500(serve: ServeProcess, path: str) -> None:
    status, answer = serve.get(path)
    assert status == 422, answer
    assert "less than or equal to 2147483647" in answer["detail"] or "integer" in answer["detail"]
    assert answer["errors"] and answer["errors"][0]["loc"][0] in ("path", "query")


def test_the_largest_integer_is_a_plain_404_and_a_delete_too(serve: ServeProcess) -> None:
    assert serve.get(f"/api/v1/recordings/{MAX_INT}") == (404, {"detail": f"no recording {MAX_INT}"})
    assert serve.get(f"/api/v1/recordings/{MAX_INT + 1}")[0] == 422  # beyond PostgreSQL's INTEGER
    assert serve.request("DELETE", f"/api/v1/recordings/{BIG}")[0] == 422
    assert serve.get(f"/api/v1/recordings?offset={MAX_INT}")[1]["data"] == []


@pytest.mark.parametrize("path", ["/api/v1/recordings?start=0.5", "/api/v1/scenes?end=1700000000"])
def test_a_number_is_not_taken_as_a_date(serve: ServeProcess, path: str) -> None:
    status, answer = serve.get(path)
    assert status == 422 and "ISO 8601" in answer["detail"], answer


def test_dates_with_and_without_an_offset_are_accepted(serve: ServeProcess) -> None:
    for query in ("start=2026-01-01", "start=2026-01-01T00:00:00Z", "end=2999-01-01T10:00:00%2B02:00"):
        status, answer = serve.get(f"/api/v1/recordings?{query}")
        assert status == 200, (query, answer)


def test_site_and_robot_names_are_bounded_like_the_title(serve: ServeProcess) -> None:
    body, ctype = multipart("clip.mp4", MP4_HEAD, {"site": "s" * 201})
    status, answer = _post(serve, body, ctype)
    assert status == 422 and answer["detail"] == "site: at most 200 characters"
    _healthy(serve)


def test_timestamps_carry_their_utc_offset(serve: ServeProcess) -> None:
    body, ctype = multipart("clip.mp4", MP4_HEAD)
    status, answer = _post(serve, body, ctype)
    assert status == 201
    assert answer["created_at"].endswith("Z") and answer["job"]["created_at"].endswith("Z")


# -- the live websocket --


def _ws(serve: ServeProcess, **kwargs: Any) -> Any:
    return connect(f"ws://127.0.0.1:{serve.port}/api/v1/stream", open_timeout=20, close_timeout=5, **kwargs)


BAD_HELLOS = {
    '{"site": {"a": 1}}': "site must be a string",
    '{"robot": [1, 2]}': "robot must be a string",
    '{"fps": NaN}': "NaN is not a JSON number",
    '{"fps": Infinity}': "Infinity is not a JSON number",
    '{"fps": 1e400}': "fps must be a finite number",
    '{"fps": "15"}': "fps must be a finite number",
    '{"fps": 0}': "fps must be a finite number",
    '{"beta": true}': "beta must be a whole number",
    '{"beta": 1e3}': "beta must be a whole number",
    '{"beta": 100000000000000000000000}': "beta must be a whole number",
    '{"method": "fast"}': "method must be one of default, paper",
    '{"detector": "mtcnn"}': "detector must be one of yunet, haar",
    '{"fusion": 3}': "fusion must be one of predominant, area, mean",
    '{"model": "no-such-model"}': "model: unknown emotion model 'no-such-model'",
    '{"model": "/etc/passwd"}': "model: unknown emotion model '/etc/passwd': name one of",
    '{"model": "/dev/zero"}': "model: unknown emotion model '/dev/zero': name one of",
    '{"smooth_tau_s": -1}': "smooth_tau_s must be a number of seconds",
    '{"smooth_tau_s": "2"}': "smooth_tau_s must be a number of seconds",
    '{"test": "yes"}': "test must be true or false",
    json.dumps({"title": "t" * 100_000}): "title is 100000 characters long; at most 300",
    '{"colour": "red"}': "unknown fields ['colour']",
    "[1, 2]": "must be a JSON object",
    "not json": "must be JSON",
    "[" * 100_000: "must be JSON",
}


@pytest.mark.parametrize("hello", list(BAD_HELLOS), ids=[h[:40] for h in BAD_HELLOS])
def test_a_bad_hello_is_an_error_message_and_a_clean_close(serve: ServeProcess, hello: str) -> None:
    with _ws(serve) as ws:
        ws.send(hello)
        answer = json.loads(ws.recv(timeout=20))
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv(timeout=20)
    assert answer["type"] == "error" and BAD_HELLOS[hello] in answer["message"], answer
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1003  # a close frame, not a drop
    _healthy(serve)


def test_a_binary_first_message_is_refused_cleanly(serve: ServeProcess) -> None:
    with _ws(serve) as ws:
        ws.send(b"\xff\xd8\xff")
        answer = json.loads(ws.recv(timeout=20))
        with pytest.raises(ConnectionClosed):
            ws.recv(timeout=20)
    assert "must be JSON text, not binary" in answer["message"]


def test_an_origin_differing_only_in_scheme_is_refused(serve: ServeProcess) -> None:
    with pytest.raises(InvalidStatus) as refused, _ws(serve, origin=f"https://127.0.0.1:{serve.port}"):
        pass
    assert refused.value.response.status_code == 403
    with _ws(serve, origin=f"http://127.0.0.1:{serve.port}") as ws:  # the same origin is welcome
        ws.send('{"title": "same origin"}')
        assert json.loads(ws.recv(timeout=30))["type"] == "ready"
        ws.send('"end"')


def bomb_png(width: int = 20_000, height: int = 20_000) -> bytes:
    """A valid grey PNG of width x height, all zeros: ~400 MB of pixels in well under 1 MB."""
    row = b"\x00" * (width + 1)  # filter byte + one byte a pixel
    z = zlib.compressobj(9)
    idat = b"".join(z.compress(row) for _ in range(height)) + z.flush()

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def _peak_rss_mb(pid: int) -> float:
    status = Path(f"/proc/{pid}/status").read_text()
    return int(next(line.split()[1] for line in status.splitlines() if line.startswith("VmHWM"))) / 1024


def test_a_decompression_bomb_over_the_websocket_is_refused_and_memory_stays_low(serve: ServeProcess) -> None:
    png = bomb_png()
    assert len(png) < 2 * 1024 * 1024
    worker = serve.worker_pid()
    with _ws(serve) as ws:
        ws.send('{"title": "bomb"}')
        assert json.loads(ws.recv(timeout=60))["type"] == "ready"
        before = _peak_rss_mb(worker)
        ws.send(png)
        answer = json.loads(ws.recv(timeout=60))
        ws.send('"end"')
        closed = json.loads(ws.recv(timeout=60))
    assert answer["type"] == "error"
    assert "20000x20000 (400.0 megapixels), over the limit of 40 megapixels" in answer["message"]
    assert closed["type"] == "closed" and closed["frames"] == 0
    assert _peak_rss_mb(worker) - before < 200  # decoding it would take 400 MB grey, 1.2 GB in colour
    assert serve.worker_pid() == worker  # the same worker, still alive
    _healthy(serve)


def test_a_text_frame_timestamp_that_is_not_a_finite_number_is_not_echoed(serve: ServeProcess) -> None:
    import base64

    import cv2
    import numpy as np

    ok, jpeg = cv2.imencode(".jpg", np.full((48, 64, 3), 128, np.uint8))
    assert ok
    with _ws(serve) as ws:
        ws.send('{"fps": 15}')
        assert json.loads(ws.recv(timeout=60))["type"] == "ready"
        ws.send(json.dumps({"jpeg": base64.b64encode(jpeg.tobytes()).decode()})[:-1] + ', "ts": 1e999}')
        raw = ws.recv(timeout=60)
        ws.send('"end"')
    assert "NaN" not in raw and "Infinity" not in raw
    answer = json.loads(raw)
    assert answer["type"] == "frame" and answer["client_ts"] is None and answer["time_s"] == 0.0
