"""``groupmood stream`` against a real ``groupmood serve`` on loopback: a video, a ROS bag, Ctrl-C,
and a server restart mid-stream that the client rides out by resuming the same recording."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.client import describe, stream_url
from app.client.stream import StreamClient, StreamSummary
from tests.bags import DEMO_CLIP, ROOT, video_frames, write_bag
from tests.web.conftest import free_port

TIMEOUT = 240  # seconds any one client run may take


@pytest.mark.parametrize(
    ("server", "token", "url"),
    [
        ("http://127.0.0.1:8000", None, "ws://127.0.0.1:8000/api/v1/stream"),
        ("https://robots.example.org/", "t0k", "wss://robots.example.org/api/v1/stream?token=t0k"),
        ("ws://10.0.0.2:9000", None, "ws://10.0.0.2:9000/api/v1/stream"),
        ("wss://h/groupmood", None, "wss://h/groupmood/api/v1/stream"),
        ("ws://h:1/api/v1/stream", None, "ws://h:1/api/v1/stream"),
        ("127.0.0.1:8000", None, "ws://127.0.0.1:8000/api/v1/stream"),
    ],
)
def test_server_urls_map_to_the_stream_endpoint(server: str, token: str | None, url: str) -> None:
    assert stream_url(server, token) == url


def test_a_server_url_that_is_not_one() -> None:
    with pytest.raises(ValueError, match="--server 'ftp://x'"):
        stream_url("ftp://x")


@pytest.mark.parametrize(
    ("event", "line"),
    [
        ({"type": "scene_started", "scene": 2, "start_frame": 31, "start_s": 12.4}, "scene 2 started at 12.4 s"),
        (
            {"type": "scene_ended", "scene": 1, "emotion": "positive", "people": 3, "start_s": 0.0, "end_s": 12.3},
            "scene 1 ended: positive, 3 people (0.0-12.3 s)",
        ),
        ({"type": "scene_ended", "scene": 4, "emotion": None, "people": 0}, "scene 4 ended: no face, 0 people"),
        ({"type": "emotion_changed", "scene": 2, "emotion": "negative"}, "scene 2: group emotion now negative"),
    ],
)
def test_event_lines(event: dict[str, Any], line: str) -> None:
    assert describe(event) == line


class Serve:
    """``groupmood serve`` on a loopback port (fixed, so it can come back on it) and a data dir."""

    def __init__(self, data: Path, port: int, **env: str) -> None:
        self.data, self.port = data, port
        self.url = f"http://127.0.0.1:{port}"
        token = env.get("GROUPMOOD_API_TOKEN")
        self.headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.log = data.parent / f"serve-{port}-{time.monotonic_ns()}.log"
        data.parent.mkdir(parents=True, exist_ok=True)
        with self.log.open("wb") as out:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "app.cli", "serve", "--data", str(data), "--port", str(port)],
                cwd=ROOT,
                stdout=out,
                stderr=subprocess.STDOUT,
                env={**os.environ, "GROUPMOOD_HEARTBEAT_S": "1", **env},
            )
        deadline = time.monotonic() + 120
        while not self.healthy():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"server did not start:\n{self.log.read_text()}")
            time.sleep(0.3)

    def healthy(self) -> bool:
        try:
            request = urllib.request.Request(f"{self.url}/api/v1/health", headers=self.headers)
            with urllib.request.urlopen(request, timeout=2) as r:
                return b'"worker":true' in r.read()
        except urllib.error.HTTPError:
            return False
        except OSError:
            return False

    def get(self, path: str) -> Any:
        request = urllib.request.Request(f"{self.url}/api/v1{path}", headers=self.headers)
        with urllib.request.urlopen(request, timeout=10) as r:
            return json.loads(r.read())

    def kill(self) -> None:
        """SIGKILL the web process; its worker (which gets SIGTERM from the kernel) must be gone too."""
        children = Path(f"/proc/{self.proc.pid}/task/{self.proc.pid}/children").read_text().split()
        self.proc.kill()
        self.proc.wait(30)
        deadline = time.monotonic() + 60
        while any(Path(f"/proc/{pid}").exists() and _alive(int(pid)) for pid in children):
            assert time.monotonic() < deadline, "the worker outlived its serve"
            time.sleep(0.1)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(40)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "State:\tZ" not in status


@pytest.fixture(scope="module")
def serve(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Serve]:
    s = Serve(tmp_path_factory.mktemp("serve") / "data", free_port())
    yield s
    s.stop()


def stream(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "app.cli", "stream", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def finish(proc: subprocess.Popen[str]) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"the client did not finish in {TIMEOUT} s:\n{err}") from None


def answers_of(stdout: str) -> list[dict[str, Any]]:
    return [json.loads(line) for line in stdout.splitlines() if line.strip()]


def test_stream_the_demo_video_fast_with_json_lines(serve: Serve) -> None:
    proc = stream(str(DEMO_CLIP), "--server", serve.url, "--fast", "--json-lines", "--robot", "qt-1", "--beta", "5")
    out, err = finish(proc)
    assert proc.returncode == 0, err
    answers = answers_of(out)
    frames = [a for a in answers if a["type"] == "frame"]
    assert [a["seq"] for a in frames] == list(range(1, 73))  # --fast: none dropped, every seq answered
    assert [a["frame"] for a in frames] == list(range(1, 73))
    closed = answers[-1]
    assert closed["type"] == "closed" and closed["frames"] == 72
    assert "scene 1 started at 0.0 s" in err  # with --json-lines the event lines go to stderr
    assert "72 frames sent, 72 answered, 0 dropped; latency p50" in err
    events = [e for a in answers for e in a.get("events", [])]
    ended = [e for e in events if e["type"] == "scene_ended"]
    assert len(ended) == closed["scenes"] and ended[0]["people"] == 1 and ended[0]["start_s"] == 0.0
    assert any(e["type"] == "emotion_changed" for e in events)
    rec = serve.get(f"/recordings/{closed['recording']}")
    assert rec["status"] == "done" and rec["frames"] == 72 and rec["robot"] == "qt-1"


def test_stream_a_bag_paced_by_its_stamps(serve: Serve, tmp_path: Path) -> None:
    stamps = [i / 10 for i in range(10)] + [3.0 + i / 10 for i in range(10)]  # a 2-second gap
    bag = write_bag(tmp_path / "visit.bag", video_frames(limit=20), kind="jpeg", stamps_s=stamps)
    proc = stream(
        str(bag),
        *("--server", serve.url, "--max-side", "320", "--jpeg-quality", "70", "--fps", "10"),
        *("--model", "minixception-ft", "--smooth", "0.5"),
    )
    out, err = finish(proc)
    assert proc.returncode == 0, err
    assert out.splitlines()[0] == "scene 1 started at 0.0 s"
    assert "scene 1 ended: " in out and "1 person" in out
    summary = out.splitlines()[-1]
    assert summary.startswith("20 frames sent, ")
    rid = int(summary.rsplit("recording ", 1)[1])
    rec = serve.get(f"/recordings/{rid}")
    assert rec["status"] == "done" and rec["width"] == 320 and rec["height"] == 180
    assert rec["settings"]["model"] == "minixception-ft" and rec["settings"]["smooth_tau_s"] == 0.5
    answered = int(summary.split(" answered")[0].rsplit(" ", 1)[1])
    assert rec["frames"] == answered


def test_ctrl_c_ends_the_stream_cleanly(serve: Serve, tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "long.bag", video_frames(limit=60), kind="jpeg", stamps_s=[i / 5 for i in range(60)])
    proc = stream(str(bag), "--server", serve.url)  # 12 s paced
    assert proc.stdout is not None
    first = proc.stdout.readline()
    assert first.startswith("scene 1 started"), first
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = finish(proc)
    assert proc.returncode == 0, err
    assert "stopping: ending the stream" in err
    summary = out.splitlines()[-1]
    sent = int(summary.split(" frames sent")[0])
    assert 0 < sent < 60
    rid = int(summary.rsplit("recording ", 1)[1])
    rec = serve.get(f"/recordings/{rid}")
    assert rec["status"] == "done" and rec["settings"]["ended"] == "end"


def test_the_client_resumes_the_recording_after_the_server_restarts(tmp_path: Path) -> None:
    data, port = tmp_path / "data", free_port()
    bag = write_bag(tmp_path / "walk.bag", video_frames(limit=72), kind="jpeg", stamps_s=[i / 8 for i in range(72)])
    first = Serve(data, port)
    proc = stream(str(bag), "--server", first.url, "--json-lines", "--retries", "30")
    assert proc.stdout is not None
    before = []
    try:
        while len(before) < 12:
            line = proc.stdout.readline()
            assert line, f"the client stopped early: {proc.stderr.read() if proc.stderr else ''}"
            before.append(json.loads(line))
        first.kill()
        second = Serve(data, port)
        try:
            out, err = finish(proc)
            rest = answers_of(out)
            assert proc.returncode == 0, err
            rid = int(err.split("streaming to recording ", 1)[1].split(" ", 1)[0])
            assert f"resumed recording {rid} at frame " in err, err
            closed = rest[-1]
            assert closed["type"] == "closed" and closed["recording"] == rid
            after = [a for a in rest if a["type"] == "frame"]
            resumed_at = int(err.split(f"resumed recording {rid} at frame ", 1)[1].split()[0])
            assert after and after[0]["frame"] == resumed_at  # numbering goes on from the stored frames
            assert [a["frame"] for a in after] == list(range(resumed_at, resumed_at + len(after)))
            assert after[0]["scene"] >= before[-1]["scene"]
            rec = second.get(f"/recordings/{rid}")
            assert rec["status"] == "done" and rec["frames"] == closed["frames"] == after[-1]["frame"]
            stored = second.get(f"/recordings/{rid}/frames")["data"]
            assert [f["number"] for f in stored] == list(range(1, rec["frames"] + 1))
        finally:
            second.stop()
    finally:
        if proc.poll() is None:
            proc.kill()
        first.stop()


def test_the_client_as_a_library_calls_back_on_events(serve: Serve, tmp_path: Path) -> None:
    from app.client import FrameFeed, StreamClient

    bag = write_bag(tmp_path / "lib.bag", video_frames(limit=15), kind="png")
    events: list[dict[str, Any]] = []
    status: list[str] = []
    client = StreamClient(
        serve.url, hello={"robot": "nao", "beta": 3}, fast=True, on_event=events.append, on_status=status.append
    )
    summary = client.run(FrameFeed(str(bag), encoding=None))
    assert (summary.sent, summary.answered, summary.dropped) == (15, 15, 0)
    assert events[0]["type"] == "scene_started" and events[-1]["type"] == "scene_ended"
    assert events[-1]["end_frame"] == 15 and summary.closed is not None
    assert status == [f"streaming to recording {summary.recordings[0]} ({client.url})"]


def test_the_client_needs_no_torch() -> None:
    code = "import sys, app.client, app.cli.stream; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


def test_an_unreachable_server_is_one_line_and_exit_2(tmp_path: Path) -> None:
    proc = stream(str(DEMO_CLIP), "--server", f"http://127.0.0.1:{free_port()}", "--retries", "1")
    out, err = finish(proc)
    assert proc.returncode == 2
    assert "the server stayed unreachable after 1 retries" in err and "Traceback" not in err


def test_stream_a_network_camera_url(serve: Serve) -> None:
    """An MJPEG-over-HTTP camera (what IP cameras serve), read by OpenCV/FFmpeg as a live source."""
    import http.server
    import threading

    import cv2

    jpegs = [cv2.imencode(".jpg", f)[1].tobytes() for f in video_frames(limit=30)]

    class Camera(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "multipart/x-mixed-replace;boundary=frame")
            self.end_headers()
            for j in jpegs:
                self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n" % len(j))
                self.wfile.write(j + b"\r\n")
                time.sleep(0.05)

        def log_message(self, *args: object) -> None:
            pass

    camera = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Camera)
    threading.Thread(target=camera.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{camera.server_address[1]}/video.mjpg"
        proc = stream(url, "--server", serve.url, "--json-lines")
        out, err = finish(proc)
    finally:
        camera.shutdown()
        camera.server_close()
    assert proc.returncode == 0, err
    answers = answers_of(out)
    frames = [a for a in answers if a["type"] == "frame"]
    assert "30 frames sent, " in err and frames
    seqs = [a["seq"] for a in frames]
    assert seqs == sorted(seqs) and set(seqs) <= set(range(1, 31))  # dropped ones are missing, in order
    rec = serve.get(f"/recordings/{answers[-1]['recording']}")
    assert rec["status"] == "done" and rec["frames"] == len(frames)


def test_the_token_is_checked(tmp_path: Path) -> None:
    server = Serve(tmp_path / "data", free_port(), GROUPMOOD_API_TOKEN="s3cret-token")
    try:
        bag = write_bag(tmp_path / "t.bag", video_frames(limit=5), kind="jpeg")
        refused = stream(str(bag), "--server", server.url, "--token", "wrong")
        out, err = finish(refused)
        assert refused.returncode == 2 and "(HTTP 403): check --token" in err and "Traceback" not in err
        ok = stream(str(bag), "--server", server.url, "--token", "s3cret-token", "--fast")
        out, err = finish(ok)
        assert ok.returncode == 0, err
        assert out.splitlines()[-1].startswith("5 frames sent, 5 answered, 0 dropped")
    finally:
        server.stop()


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [("--fps", "nan", "--fps must be"), ("--fps", "0", "--fps must be"), ("--smooth", "-1", "--smooth must be")],
)
def test_a_bad_stream_option_is_a_usage_error(capsys, option: str, value: str, message: str) -> None:  # type: ignore[no-untyped-def]
    from app.cli import main

    assert main(["stream", str(DEMO_CLIP), "--server", "http://127.0.0.1:9", option, value]) == 2
    assert message in capsys.readouterr().err


def test_the_client_lowers_its_rate_when_the_server_asks_and_says_so() -> None:
    notes: list[str] = []
    client = StreamClient("http://127.0.0.1:1", hello={"fps": 15}, on_status=notes.append)
    client._slow_down({"fps": 8.0, "message": "the server read 9 of the last 30 frames"})
    assert client.max_fps == 8.0
    assert notes == [
        "the server cannot keep up: sending at most 8 frames/s (was 15); the server read 9 of the last 30 frames"
    ]
    client._slow_down({"fps": 12.0})  # never back up on its own word: only lower
    client._slow_down({"fps": "fast"})
    assert client.max_fps == 8.0 and len(notes) == 1
    summary = StreamSummary(sent=10, answered=10, from_tracks=4, latencies_ms=[5.0, 7.0])
    assert summary.line().startswith("10 frames sent, 10 answered (4 from tracks), 0 dropped;")
