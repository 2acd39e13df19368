"""Reliability benchmark (issue 28): each hostile or careless case against a real `groupmood serve` on
loopback, with what is expected and what happened, the worker's memory before and after bursts of
live streams, and reads under load (one job and N readers, p95 per endpoint). Bounded in count and
time; nothing leaves 127.0.0.1.

    python -m benchmarks.hardening                      # every case, then 30 readers for 120 s
    python -m benchmarks.hardening --readers 10 --seconds 20 --streams 10
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import socket
import statistics
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.service.serve_process import ServeProcess, multipart  # noqa: E402

VIDEOS = ROOT / "tests" / "data" / "videos"
LIMITS = {
    "GROUPMOOD_HEADER_TIMEOUT_S": "2",
    "GROUPMOOD_BODY_TIMEOUT_S": "2",
    "GROUPMOOD_UPLOAD_TIMEOUT_S": "5",
    "GROUPMOOD_WS_HELLO_TIMEOUT_S": "2",
    "GROUPMOOD_WS_IDLE_TIMEOUT_S": "2",
    "GROUPMOOD_MAX_LIVE_STREAMS": "64",
}
PATIENCE_S = 30


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise LookupError(pid)


def frames(count: int) -> list[bytes]:
    import cv2

    cap = cv2.VideoCapture(str(VIDEOS / "single_face.mp4"))
    out: list[bytes] = []
    while len(out) < count:
        ok, image = cap.read()
        if not ok:
            cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            continue
        out.append(cv2.imencode(".jpg", image)[1].tobytes())
    cap.release()
    return out


def one_stream(port: int, jpegs: list[bytes]) -> dict[str, Any]:
    """A live stream: hello, the frames, "end"; its last message (``closed``)."""
    from websockets.sync.client import connect

    last: dict[str, Any] = {}
    with connect(f"ws://127.0.0.1:{port}/api/v1/stream", open_timeout=60, close_timeout=30, max_size=None) as ws:
        ws.send(json.dumps({"site": "benchmark", "fps": 10}))
        json.loads(ws.recv(timeout=60))
        for jpeg in jpegs:
            ws.send(jpeg)
        ws.send("end")
        try:
            while True:
                last = json.loads(ws.recv(timeout=120))
        except Exception:  # closed
            pass
    return last


def stream_burst(port: int, streams: int, jpegs: list[bytes]) -> int:
    """``streams`` streams at once; how many ended as they should (every frame answered, ``closed``)."""
    ends: list[dict[str, Any]] = []

    def run() -> None:
        try:
            ends.append(one_stream(port, jpegs))
        except Exception as exc:  # a stream that breaks is counted, not the end of the run
            ends.append({"type": "broken", "error": str(exc)})

    threads = [threading.Thread(target=run) for _ in range(streams)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(600)
    return sum(e.get("type") == "closed" and e.get("frames") == len(jpegs) for e in ends)


def worker_memory(
    serve: ServeProcess, streams: int, rounds: int = 2, frames_each: int = 30
) -> tuple[list[float], list[int]]:
    """The worker's RSS (MB): after one warm-up stream, then after each round of ``streams`` parallel
    streams has ended (a few seconds later); and how many streams of each round ended as they should."""
    pid = serve.worker_pid()
    jpegs = frames(frames_each)
    one_stream(serve.port, jpegs[:10])
    time.sleep(2)
    seen, closed = [rss_mb(pid)], []
    for _ in range(rounds):
        closed.append(stream_burst(serve.port, streams, jpegs))
        time.sleep(3)
        seen.append(rss_mb(pid))
    return seen, closed


# ---- the cases ---------------------------------------------------------------------------------


def _raw(serve: ServeProcess, data: bytes = b"", trickle: bytes = b"", every_s: float = 0.0) -> tuple[bytes, float]:
    """Send ``data`` (then ``trickle`` a byte every ``every_s``); what came back and when it closed."""
    started = time.monotonic()
    got = b""
    with socket.create_connection(("127.0.0.1", serve.port), timeout=PATIENCE_S) as sock:
        if data:
            sock.sendall(data)
        for byte in trickle:
            time.sleep(every_s)
            try:
                sock.sendall(bytes([byte]))
            except OSError:
                break
            sock.setblocking(False)
            try:
                got += sock.recv(65536)
            except BlockingIOError:
                pass
            finally:
                sock.setblocking(True)
            if got or time.monotonic() - started > PATIENCE_S:
                break
        try:
            while chunk := sock.recv(65536):
                got += chunk
        except (ConnectionResetError, TimeoutError):
            pass
    return got, time.monotonic() - started


def _status_line(answer: bytes) -> str:
    return answer.split(b"\r\n", 1)[0].decode(errors="replace") or "(closed, nothing sent)"


def case_model_path(serve: ServeProcess) -> str:
    body, ctype = multipart("v.mp4", (VIDEOS / "single_face.mp4").read_bytes(), {"model": "/etc/passwd"})
    status, answer = serve.request("POST", "/api/v1/recordings", body, {"Content-Type": ctype})
    return f"{status} {str(answer.get('detail', ''))[:60]}"


def case_nul(serve: ServeProcess) -> str:
    body, ctype = multipart("v.mp4", (VIDEOS / "single_face.mp4").read_bytes(), {"site": "Hall\x002"})
    status, _ = serve.request("POST", "/api/v1/recordings", body, {"Content-Type": ctype})
    query, _ = serve.get("/api/v1/recordings?status=done%00")
    left = len(list((serve.data / "uploads").glob("*")))
    return f"{status} / ?status= {query} / {left} files left"


def case_idle(serve: ServeProcess) -> str:
    answer, took = _raw(serve)
    return f"{_status_line(answer)} after {took:.1f} s"


def case_headers(serve: ServeProcess) -> str:
    answer, took = _raw(serve, b"GET / HTTP/1.1\r\nHost: x\r\n", b"X" * 100, 0.5)
    return f"{_status_line(answer)} after {took:.1f} s"


def case_body(serve: ServeProcess) -> str:
    head = (
        b"POST /api/v1/recordings HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
        b'Content-Length: 100000\r\n\r\n--b\r\nContent-Disposition: form-data; name="file"; filename="v.mp4"'
        b"\r\n\r\n\x00\x00\x00\x18ftypmp42"
    )
    answer, took = _raw(serve, head, b"\x00" * 100, 1.0)
    return f"{_status_line(answer)} after {took:.1f} s"


def case_connections(serve: ServeProcess) -> str:
    held = [socket.create_connection(("127.0.0.1", serve.port), timeout=PATIENCE_S) for _ in range(64)]
    try:
        answer, _ = _raw(serve)
    finally:
        for sock in held:
            sock.close()
    return _status_line(answer)


def _ws_close(serve: ServeProcess, hello: str | None) -> str:
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    started = time.monotonic()
    messages: list[str] = []
    with connect(f"ws://127.0.0.1:{serve.port}/api/v1/stream", open_timeout=30, close_timeout=5) as ws:
        if hello is not None:
            ws.send(hello)
        try:
            while True:
                messages.append(json.loads(ws.recv(timeout=PATIENCE_S)).get("type", "?"))
                if messages == ["ready"]:  # the idle time-out counts from here (the worker made the recording)
                    started = time.monotonic()
        except ConnectionClosed as closed:
            code = closed.rcvd.code if closed.rcvd else None
    since = "since ready" if messages[:1] == ["ready"] else "since connecting"
    return f"close {code} after {time.monotonic() - started:.1f} s {since} ({', '.join(messages)})"


def case_forwarded(serve: ServeProcess, token_serve: ServeProcess) -> str:
    codes = []
    for i in range(15):
        request = urllib.request.Request(
            token_serve.url + "/api/v1/recordings",
            headers={"Authorization": "Bearer wrong", "X-Forwarded-For": f"203.0.113.{i}"},
        )
        try:
            urllib.request.urlopen(request, timeout=10).close()
            codes.append(200)
        except urllib.error.HTTPError as err:
            codes.append(err.code)
    return f"{codes.count(401)} x 401, then {codes.count(429)} x 429"


def case_headers_present(serve: ServeProcess) -> str:
    with urllib.request.urlopen(serve.url + "/", timeout=10) as r:
        h = r.headers
    names = ["Content-Security-Policy", "X-Content-Type-Options", "Referrer-Policy", "X-Frame-Options"]
    return ", ".join(n for n in names if h.get(n)) or "none"


def case_truncated(serve: ServeProcess, tmp: Path) -> str:
    data = (VIDEOS / "single_face.mp4").read_bytes()
    rec = serve.upload(_write(tmp / "cut.mp4", data[: len(data) // 2]))
    done = serve.wait_for(rec["id"], {"done", "failed"})
    return f"{done['status']}: {str(done.get('error'))[:40]}"


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def case_fifo(tmp: Path) -> str:
    import stat

    from app.pipeline.export import write_json
    from app.pipeline.types import Analysis, SourceInfo

    fifo = tmp / "out.fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    write_json(Analysis(SourceInfo("v.mp4", 0, 30.0, 640, 360), {}, [], (), None), fifo)
    reader.join(20)
    kind = "a FIFO" if stat.S_ISFIFO(fifo.stat().st_mode) else "a regular file"
    return f"still {kind}, {len(got[0]) if got else 0} bytes read"


def case_allow(serve: ServeProcess) -> str:
    request = urllib.request.Request(serve.url + "/api/v1/recordings/1", method="PUT")
    try:
        urllib.request.urlopen(request, timeout=10)
    except urllib.error.HTTPError as err:
        return f"{err.code} Allow: {err.headers.get('Allow')}"
    return "accepted"


def case_migration(tmp: Path) -> str:
    from app.db.migrate import downgrade, upgrade
    from app.db.session import make_engine
    from tests.service.test_migration_data import RECORDINGS, _populate, _rows

    engine = make_engine(f"sqlite:///{tmp / 'migrate.db'}")
    upgrade(engine, "0001")
    _populate(engine)
    upgrade(engine, "0003")
    before = _rows(engine)
    downgrade(engine, "0002")
    after = _rows(engine)
    engine.dispose()
    assert before["recording"] == RECORDINGS
    kept = ", ".join(f"{t} {before[t]}->{after[t]}" for t in ("job", "frame", "scene"))
    return kept


# ---- reads under load ------------------------------------------------------------------------------


READS = [
    "/api/v1/recordings",
    "/api/v1/recordings/{rid}",
    "/api/v1/recordings/{rid}/timeline?bins=800",
    "/api/v1/recordings/{rid}/frames?start=1&end=100",
    "/api/v1/recordings/{rid}/scenes",
    "/api/v1/scenes",
    "/",
]


def reads_under_load(serve: ServeProcess, readers: int, seconds: float) -> dict[str, list[float]]:
    """One job analysing while ``readers`` threads read the endpoints in turn for ``seconds``."""
    done = serve.upload(VIDEOS / "single_face.mp4")
    serve.wait_for(done["id"], {"done"})
    serve.upload(VIDEOS / "WolfgangLanger_Pexels.mp4")  # the job running meanwhile
    rid = done["id"]
    times: dict[str, list[float]] = {path: [] for path in READS}
    stop = time.monotonic() + seconds

    def read(offset: int) -> None:
        i = offset
        while time.monotonic() < stop:
            path = READS[i % len(READS)]
            started = time.perf_counter()
            try:
                with urllib.request.urlopen(serve.url + path.format(rid=rid), timeout=30) as r:
                    r.read()
            except OSError:
                pass
            times[path].append(time.perf_counter() - started)
            i += 1

    threads = [threading.Thread(target=read, args=(n,)) for n in range(readers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(seconds + 60)
    return times


def p95(values: list[float]) -> float:
    return statistics.quantiles(values, n=20)[-1] if len(values) >= 20 else max(values, default=0.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--streams", type=int, default=20, help="parallel live streams per memory round")
    parser.add_argument("--readers", type=int, default=30)
    parser.add_argument("--seconds", type=float, default=120.0, help="how long the readers read")
    args = parser.parse_args()
    started_cpu = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory(prefix="gm-hardening-") as folder:
        tmp = Path(folder)
        serve = ServeProcess(tmp / "data", **LIMITS).start()
        token = ServeProcess(tmp / "token" / "data", GROUPMOOD_API_TOKEN="benchmark-token-0123456789").start()
        rows: list[tuple[str, str, Callable[[], str]]] = [
            ("1 model=/etc/passwd in an upload", "422, names allowed models", lambda: case_model_path(serve)),
            ("2 downgrade 0003->0002, populated SQLite", "every row kept", lambda: case_migration(tmp)),
            ("3 NUL in site and ?status=", "422 / 422 / 0 files", lambda: case_nul(serve)),
            ("4 TCP connection sends nothing", "408 within 2 s", lambda: case_idle(serve)),
            ("4 headers never finished", "408 within 2 s", lambda: case_headers(serve)),
            ("4 body trickled, 1 byte/s", "408 within 5 s", lambda: case_body(serve)),
            ("4 65th connection from one address", "503", lambda: case_connections(serve)),
            ("4 websocket never says hello", "close 1008 within 2 s", lambda: _ws_close(serve, None)),
            ("4 hello, then no frame", "error after 2 s idle, closed", lambda: _ws_close(serve, '{"site": "idle"}')),
            ("6 15 wrong tokens, new X-Forwarded-For each", "429 after 10", lambda: case_forwarded(serve, token)),
            ("7 security headers on /", "all four", lambda: case_headers_present(serve)),
            (
                "8 truncated MP4 (moov at the end)",
                "failed: the file looks cut short",
                lambda: case_truncated(serve, tmp),
            ),
            ("8 --json to a FIFO", "still a FIFO", lambda: case_fifo(tmp)),
            ("10 PUT /recordings/1", "405 Allow: DELETE, GET, PATCH", lambda: case_allow(serve)),
        ]
        try:
            print(f"{'case':<46} {'expected':<34} got")
            for name, expected, run in rows:
                try:
                    got = run()
                except Exception as exc:  # a case that breaks is a result, not the end of the run
                    got = f"ERROR {type(exc).__name__}: {exc}"
                print(f"{name:<46} {expected:<34} {got}", flush=True)
            seen, closed = worker_memory(serve, args.streams)
            rounds = " -> ".join(f"{mb:.0f}" for mb in seen)
            print(
                f"{'5 worker RSS, MB: baseline -> after each round':<46} {'within 10% of baseline':<34} {rounds} "
                f"({args.streams} streams x 30 frames per round; {' and '.join(map(str, closed))} ended in full)",
                flush=True,
            )
            token.stop()
            times = reads_under_load(serve, args.readers, args.seconds)
        finally:
            serve.stop()
            token.stop()
    print(f"\nreads under load: one job analysing, {args.readers} readers, {args.seconds:.0f} s")
    print(f"{'endpoint':<48} {'requests':>8} {'p50 ms':>8} {'p95 ms':>8}")
    for path, values in times.items():
        median = statistics.median(values) * 1000 if values else 0.0
        print(f"{path:<48} {len(values):>8} {median:>8.0f} {p95(values) * 1000:>8.0f}")
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = used.ru_utime + used.ru_stime - started_cpu.ru_utime - started_cpu.ru_stime
    print(f"\nCPU-seconds of the server processes (web + worker), whole run: {cpu:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
