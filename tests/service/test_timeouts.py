"""Connections that cannot be held open, against a real `groupmood serve` over real sockets: each
kind of idle or slow connection is cut within its time-out (short ones here), one client address
holds a bounded number of connections, and live streams are capped with a clear refusal."""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from tests.service.serve_process import ServeProcess

LIMITS = {
    "GROUPMOOD_HEADER_TIMEOUT_S": "1",
    "GROUPMOOD_BODY_TIMEOUT_S": "1.5",
    "GROUPMOOD_UPLOAD_TIMEOUT_S": "3",
    "GROUPMOOD_MAX_CONNECTIONS_PER_CLIENT": "6",
    "GROUPMOOD_WS_HELLO_TIMEOUT_S": "1",
    "GROUPMOOD_WS_IDLE_TIMEOUT_S": "1.5",
    "GROUPMOOD_MAX_LIVE_STREAMS": "1",
}
#: how long a test waits for the server to act (the limits above are 1-3 s): a bound, not a goal
PATIENCE_S = 20


@pytest.fixture(scope="module")
def serve(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServeProcess]:
    s = ServeProcess(tmp_path_factory.mktemp("timeouts") / "data", **LIMITS).start()
    yield s
    s.stop()


def _socket(serve: ServeProcess) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", serve.port), timeout=PATIENCE_S)
    return sock


def _until_closed(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection (socket.timeout if it never does)."""
    got = b""
    try:
        while chunk := sock.recv(65536):
            got += chunk
    except ConnectionResetError:  # closed while our bytes were in flight: what came before counts
        pass
    return got


def test_a_connection_that_sends_nothing_is_closed_with_408(serve: ServeProcess) -> None:
    with _socket(serve) as sock:
        answer = _until_closed(sock)
    assert answer.startswith(b"HTTP/1.1 408 ") and b"GROUPMOOD_HEADER_TIMEOUT_S" in answer


def test_headers_that_never_finish_are_cut(serve: ServeProcess) -> None:
    with _socket(serve) as sock:
        sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        for _ in range(3):  # a header line now and then, never the blank line that ends them
            time.sleep(0.4)
            try:
                sock.sendall(b"X-Slow: 1\r\n")
            except OSError:
                break
        answer = _until_closed(sock)
    assert answer.startswith(b"HTTP/1.1 408 "), answer


def test_a_kept_alive_connection_is_cut_too_when_its_next_request_stalls(serve: ServeProcess) -> None:
    with _socket(serve) as sock:
        sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        first = sock.recv(65536)
        assert first.startswith(b"HTTP/1.1 200 ")
        sock.sendall(b"GET /api/v1/health HTTP/1.1\r\n")
        answer = _until_closed(sock)
    assert b"408 Request Timeout" in answer


def test_a_body_trickled_under_the_gap_time_out_is_cut_by_the_total_deadline(serve: ServeProcess) -> None:
    boundary = "gmtrickle"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="v.mp4"\r\n\r\n'
    ).encode() + b"\x00\x00\x00\x18ftypmp42"
    with _socket(serve) as sock:
        sock.sendall(
            b"POST /api/v1/recordings HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            + f"Content-Type: multipart/form-data; boundary={boundary}\r\nContent-Length: 100000\r\n\r\n".encode()
            + head
        )
        answer = b""
        for _ in range(PATIENCE_S * 2):  # a byte every 0.5 s: each gap well under the 1.5 s time-out
            time.sleep(0.5)
            try:
                sock.sendall(b"\x00")
            except OSError:
                break
            sock.setblocking(False)
            try:
                answer += sock.recv(65536)
            except BlockingIOError:
                pass
            finally:
                sock.setblocking(True)
            if answer:
                break
        sock.settimeout(PATIENCE_S)
        answer += _until_closed(sock)
    assert answer.startswith(b"HTTP/1.1 408 "), answer
    assert b"the upload took longer than 3 s (GROUPMOOD_UPLOAD_TIMEOUT_S)" in answer
    assert list((serve.data / "uploads").glob(".upload-*")) == []


def test_one_client_holds_a_bounded_number_of_connections(serve: ServeProcess) -> None:
    held = [_socket(serve) for _ in range(6)]
    try:
        with _socket(serve) as extra:
            answer = _until_closed(extra)
        assert answer.startswith(b"HTTP/1.1 503 ") and b"GROUPMOOD_MAX_CONNECTIONS_PER_CLIENT" in answer
    finally:
        for sock in held:
            sock.close()
    deadline = time.monotonic() + PATIENCE_S
    while serve.get("/api/v1/health")[0] != 200:  # once those are closed, the client is served again
        assert time.monotonic() < deadline
        time.sleep(0.2)


def _ws(serve: ServeProcess) -> Any:
    return connect(f"ws://127.0.0.1:{serve.port}/api/v1/stream", open_timeout=PATIENCE_S, close_timeout=5)


def _closed(ws: Any) -> tuple[list[dict[str, Any]], int | None]:
    """The messages until the server closes, and its close code (None: dropped without a close frame)."""
    messages = []
    try:
        while True:
            messages.append(json.loads(ws.recv(timeout=PATIENCE_S)))
    except ConnectionClosed as closed:
        return messages, closed.rcvd.code if closed.rcvd else None


def test_a_websocket_that_never_says_hello_is_closed_with_a_reason(serve: ServeProcess) -> None:
    with _ws(serve) as ws:  # the client answers the server's pings all along
        messages, code = _closed(ws)
    assert code == 1008
    assert messages[0]["type"] == "error" and "no first message within 1 s" in messages[0]["message"]


def test_a_stream_that_sends_no_frame_is_ended_and_a_second_stream_is_refused_meanwhile(serve: ServeProcess) -> None:
    with _ws(serve) as ws:
        ws.send(json.dumps({"site": "idle"}))
        ready = json.loads(ws.recv(timeout=PATIENCE_S))
        assert ready["type"] == "ready"
        with _ws(serve) as second:  # the cap is one stream
            second.send(json.dumps({"site": "second"}))
            refused, code = _closed(second)
        assert code == 1013 and refused[0]["retry_after_s"] > 0
        assert "at its limit of 1 live streams (GROUPMOOD_MAX_LIVE_STREAMS)" in refused[0]["message"]
        messages, code = _closed(ws)  # then the first, sending nothing, is ended
    assert code == 1000
    assert messages[0]["type"] == "error" and "no frame for 1.5 s" in messages[0]["message"]
    assert messages[-1]["type"] == "closed" and messages[-1]["recording"] == ready["recording"], messages
    status, body = serve.get(f"/api/v1/recordings/{ready['recording']}")
    assert status == 200 and body["status"] != "live", body
    with _ws(serve) as again:  # the place is free again
        again.send(json.dumps({"site": "again"}))
        assert json.loads(again.recv(timeout=PATIENCE_S))["type"] == "ready"
        again.send("end")


def test_a_client_that_goes_away_mid_upload_is_one_log_line_and_leaves_no_file(serve: ServeProcess) -> None:
    before = len(serve.log.read_bytes())
    boundary = "gmgone"
    with _socket(serve) as sock:
        sock.sendall(
            b"POST /api/v1/recordings HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            + f"Content-Type: multipart/form-data; boundary={boundary}\r\nContent-Length: 1000000\r\n\r\n".encode()
            + f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="v.mp4"\r\n\r\n'.encode()
            + b"\x00\x00\x00\x18ftypmp42"
            + b"\x00" * 50_000
        )
        time.sleep(0.3)  # the server has begun reading the file
    deadline = time.monotonic() + PATIENCE_S
    while b"upload cut" not in serve.log.read_bytes()[before:]:
        assert time.monotonic() < deadline, serve.log.read_bytes()[before:].decode(errors="replace")
        time.sleep(0.1)
    time.sleep(0.5)  # anything else it would log about it
    logged = serve.log.read_bytes()[before:].decode(errors="replace")
    assert "Traceback" not in logged and "unhandled error" not in logged, logged
    assert [line for line in logged.splitlines() if "upload" in line.lower()] == [
        line for line in logged.splitlines() if "upload cut: the client went away after" in line
    ]
    assert len([line for line in logged.splitlines() if "upload cut" in line]) == 1
    assert list((serve.data / "uploads").glob(".upload-*")) == []
