"""``groupmood stream``: a robot's camera (or a video, a camera URL, a ROS bag) to a groupmood server."""

from __future__ import annotations

import argparse
import json
import sys

STREAM_EPILOG = """\
SOURCE:
  0, 1, ...           a camera by its index (the robot's head camera is often 0)
  visit.mp4           a video file, sent at its own frame rate (--fast: as fast as the server answers)
  rtsp://cam/stream   a network camera (RTSP, HTTP MJPEG: anything OpenCV/FFmpeg opens)
  run.bag             a ROS bag (.bag, .db3, .mcap, ROS 2 folder), paced by its header stamps

It prints one line per scene event ("scene 2 started at 12.4 s", "scene 1 ended: positive,
3 people") and a summary at the end; --json-lines prints every answer as one JSON line on stdout
instead (the event lines then go to stderr). When the server goes away it reconnects with
back-off and resumes the same recording. Ctrl-C ends the stream cleanly.

examples:
  groupmood stream 0 --server http://192.168.1.20:8000 --token TOKEN --robot pepper-1 --site "Hall 2"
  groupmood stream visit.mp4 --server http://127.0.0.1:8000 --fast --json-lines > answers.jsonl
  groupmood stream run.bag --topic /pepper/camera/front/image_raw --server ws://127.0.0.1:8000
"""


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "stream",
        help="stream a camera, a video, a camera URL or a ROS bag to a groupmood server",
        description="Stream frames to a running `groupmood serve` and print the scene events it answers.",
        epilog=STREAM_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("source", help="camera index (0), video file, camera URL (rtsp://, http://) or ROS bag")
    p.add_argument(
        "--server", required=True, help="the service's base URL: http://host:port, https://..., ws://..., wss://..."
    )
    p.add_argument("--token", default=None, help="API token (needed when the server is not bound to 127.0.0.1)")
    p.add_argument("--site", default=None, help="where the robot is (stored with the recording)")
    p.add_argument("--robot", default=None, help="the robot's name (stored with the recording)")
    p.add_argument("--title", default=None, help="the recording's title (default: Live ROBOT)")
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frame rate told to the server (default: the file's or camera's); cameras are thinned to it",
    )
    p.add_argument("--beta", type=int, default=None, help="frames per block for scene detection (default 10)")
    p.add_argument("--method", choices=["default", "paper"], default=None, help="the server's method (default)")
    p.add_argument(
        "--model",
        default=None,
        help="the emotion model the server reads with (default: the method's; e.g. minixception-ft, "
        "2 ms a face against about 10 for the default's two networks, for a server that cannot keep up)",
    )
    p.add_argument(
        "--smooth",
        type=float,
        default=None,
        metavar="S",
        help="time constant in seconds of each face's smoothing on the server (default 2; lower: "
        "changes show sooner, readings flicker more; 0: off)",
    )
    p.add_argument("--topic", default=None, help="ROS bags: the image topic (when the bag has several)")
    p.add_argument("--fast", action="store_true", help="files and bags: send as fast as the server answers")
    p.add_argument("--jpeg-quality", type=int, default=80, metavar="Q", help="JPEG quality 1-100 (default 80)")
    p.add_argument(
        "--max-side", type=int, default=0, metavar="PX", help="scale frames down to this longer side (default: keep)"
    )
    p.add_argument("--json-lines", action="store_true", help="print every answer as one JSON line on stdout")
    p.add_argument("--no-resume", action="store_true", help="after a reconnect, start a new recording")
    p.add_argument(
        "--retries", type=int, default=8, metavar="N", help="reconnect attempts in a row before giving up (default 8)"
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import asyncio
    import signal

    from app.cli.common import EXIT_USAGE
    from app.client import Encoding, FrameFeed, StreamClient, StreamError, describe

    if args.fps is not None and not 0 < args.fps <= 1000:  # NaN too
        raise ValueError("--fps must be a number above 0 and at most 1000")
    if args.beta is not None and args.beta < 1:
        raise ValueError("--beta must be at least 1")
    if args.smooth is not None and not 0 <= args.smooth <= 30:
        raise ValueError("--smooth must be 0 (off) to 30 seconds")
    feed = FrameFeed(args.source, topic=args.topic, encoding=Encoding(args.jpeg_quality, args.max_side))
    human = sys.stderr if args.json_lines else sys.stdout

    def on_event(event: dict[str, object]) -> None:
        print(describe(event), file=human, flush=True)

    def on_answer(answer: dict[str, object]) -> None:
        print(json.dumps(answer, separators=(",", ":")), flush=True)

    hello = {
        "site": args.site,
        "robot": args.robot,
        "title": args.title,
        "fps": args.fps,
        "beta": args.beta,
        "method": args.method,
        "model": args.model,
        "smooth_tau_s": args.smooth,
    }
    client = StreamClient(
        args.server,
        token=args.token,
        hello=hello,
        fast=args.fast,
        on_event=on_event,
        on_answer=on_answer if args.json_lines else None,
        max_retries=args.retries,
        resume=not args.no_resume,
    )

    async def main() -> None:
        loop = asyncio.get_running_loop()

        def interrupted() -> None:
            print("stopping: ending the stream (Ctrl-C again to quit at once)", file=sys.stderr)
            client.stop()
            loop.remove_signal_handler(signal.SIGINT)

        loop.add_signal_handler(signal.SIGINT, interrupted)
        loop.add_signal_handler(signal.SIGTERM, client.stop)
        await client.stream(feed)

    try:
        asyncio.run(main())
    except BrokenPipeError:  # `groupmood stream ... --json-lines | head`: the reader left
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except StreamError as exc:
        print(f"groupmood: error: {exc}", file=sys.stderr)
        print(client.summary.line(), file=sys.stderr)
        return EXIT_USAGE
    closed = client.summary.closed
    if closed:
        print(
            f"recording {closed.get('recording')}: {closed.get('frames')} frames, {closed.get('scenes')} scenes, "
            f"emotion {closed.get('emotion') or 'no face'}",
            file=human,
        )
    print(client.summary.line(), file=human)
    return 0
