"""Speed on video that looks like a robot's, stage by stage, against the FER package in the same run.

    python -m benchmarks.robot_speed                       # walkthroughs at 15 and 30 fps, speed video, FER
    python -m benchmarks.robot_speed --set far_search_scale=0 --set max_detects_per_s=0
    python -m benchmarks.robot_speed --live                # also frame by frame (the live engine)
    python -m benchmarks.robot_speed --no-fer --videos 1   # quicker

Videos: the held-out walkthroughs ``benchmarks.accuracy`` makes (640x480, 3 groups of 2-4 people
each, faces 20 -> 140 px, sweeps; the same seeds and files, made if missing under --out) at 15 and
30 fps, and ``benchmarks.speed``'s 1-minute video (faces of 60-150 px, 30 fps). Each measurement runs
in a fresh process; the table gives, per video:

- frames/s of the analysis (wall, model loading excluded) and of the whole process (with imports
  and loading, as ``time groupmood analyze`` would see it), and CPU-seconds per frame (user + system,
  all threads: steadier than wall time when the machine is shared);
- a time per stage in ms per frame: decode, detect (the detector at its own scale plus tracking and
  cropping), far (the far-face search of the whole frame), regions (the far search around tracked
  small faces), look (the second look around tracks), classify, fuse (per
  frame fusion and the forward filter), smooth (the two-sided pass), store (the JSON document);
- how many far searches and second looks ran, and how many crops were read, per frame.

The FER package runs in its own virtualenv (``--fer-python``, default /work/fer-venv/bin/python;
``pip install fer tensorflow-cpu "setuptools<81"`` there: fer still imports pkg_resources) on the
same videos in the same run: its Haar cascade and mini-Xception, frame by frame, as its own
``Video`` class does.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

from benchmarks.shared import faces_dev
from benchmarks.speed import OUT, make_video, settings

FER_PYTHON = Path("/work/fer-venv/bin/python")
T = TypeVar("T")
STAGES = ("decode", "detect", "far", "regions", "look", "classify", "fuse", "smooth", "store")


def cpu_s(who: int = resource.RUSAGE_SELF) -> float:
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


def walk_videos(n: int, fps: float, out: Path) -> list[Path]:
    """The first ``n`` held-out walkthroughs of benchmarks.accuracy at ``fps`` (made if missing)."""
    from benchmarks.accuracy import held_out, walkthroughs
    from benchmarks.synth import load_people

    return [w.path for w in walkthroughs(held_out(load_people(faces_dev())), n, out, fps=fps)]


class Profile:
    """Exclusive wall and CPU seconds per stage: a stage called inside another (the far search
    inside detection) is charged to itself alone. CPU is the process's (all threads), so stages
    must not overlap: :func:`child_recording` runs them one after another."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.cpu: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.calls: dict[str, int] = dict.fromkeys(STAGES, 0)
        self._stack: list[str] = []
        self._mark = (time.perf_counter(), cpu_s())

    def _charge(self) -> None:
        now = (time.perf_counter(), cpu_s())
        if self._stack:
            self.wall[self._stack[-1]] += now[0] - self._mark[0]
            self.cpu[self._stack[-1]] += now[1] - self._mark[1]
        self._mark = now

    def wrap(self, stage: str, fn: Callable[..., T]) -> Callable[..., T]:
        def timed(*args: object, **kwargs: object) -> T:
            self._charge()
            self._stack.append(stage)
            self.calls[stage] += 1
            try:
                return fn(*args, **kwargs)
            finally:
                self._charge()
                self._stack.pop()

        return timed

    def iterate(self, stage: str, items: Iterable[T]) -> Iterator[T]:
        it = iter(items)
        step = self.wrap(stage, lambda: next(it, None))
        while (item := step()) is not None:
            yield item


def child_recording(video: Path, method: str, overrides: list[str], *, stages: bool) -> dict[str, float]:
    """One video read as ``groupmood analyze`` reads it. ``stages``: the stages run one after
    another (no detection thread) and each is timed, wall and CPU; else ``analyze`` as it is."""
    from app.pipeline.analyzer import FrameAnalyzer
    from app.pipeline.classify import make_classifier
    from app.pipeline.config import PipelineConfig
    from app.pipeline.detect import make_detector
    from app.pipeline.export import write_json
    from app.pipeline.run import _batches, analyze, smooth_recording, summarise
    from app.pipeline.sources import open_source
    from app.pipeline.store import FrameStore

    config = PipelineConfig.for_method(method, **settings(overrides))
    detector, classifier = make_detector(config), make_classifier(config.model)
    source = open_source(video)
    prof = Profile()
    reads = 0
    predict = classifier.predict

    def counted(crops: Sequence[object]) -> object:
        nonlocal reads
        reads += len(crops)
        return predict(crops)  # type: ignore[arg-type]

    classifier.predict = prof.wrap("classify", counted)  # type: ignore[method-assign]
    for name, stage in (("_far", "far"), ("detect_regions", "regions"), ("detect_near", "look")):
        if hasattr(detector, name):
            setattr(detector, name, prof.wrap(stage, getattr(detector, name)))
    wall0, cpu0 = time.perf_counter(), cpu_s()
    if stages:
        fps = source.info.fps or config.default_fps
        analyzer = FrameAnalyzer(config, detector, classifier, fps=fps, two_sided=config.smooth_two_sided)
        analyzer.detect = prof.wrap("detect", analyzer.detect)  # type: ignore[method-assign]
        analyzer._fuse_frame = prof.wrap("fuse", analyzer._fuse_frame)  # type: ignore[method-assign]
        frames = prof.iterate("decode", source)
        results = FrameStore()
        for result in analyzer.classify_stream(analyzer.detect(b) for b in _batches(frames, config.batch_frames)):
            results.append(result)
        if config.smoothing and config.smooth_two_sided:
            results = prof.wrap("smooth", smooth_recording)(results, config, fps)
        analysis = summarise(source.info, config, results)
    else:
        analysis = analyze(source, config, detector, classifier)
    with tempfile.TemporaryDirectory() as tmp:
        prof.wrap("store", write_json)(analysis, Path(tmp) / "out.json")
    wall, cpu = time.perf_counter() - wall0, cpu_s() - cpu0
    n = len(analysis.frames)
    out = {"frames": n, "wall_s": wall, "cpu_s": cpu}
    if stages:
        out |= {s: prof.wall[s] for s in STAGES} | {f"{s}_cpu": prof.cpu[s] for s in STAGES}
    out |= {
        "far_calls": prof.calls["far"] / n,
        "region_calls": prof.calls["regions"] / n,
        "look_calls": prof.calls["look"] / n,
        "reads": reads / n,
        "faces": sum(len(f.faces) for f in analysis.frames) / n,
    }
    return out


def child_live(video: Path, method: str, overrides: list[str]) -> dict[str, float]:
    """Frame by frame through the live engine (one FrameAnalyzer, forward smoothing, far search as
    live streams get it): the time each frame takes, its p50 and p95."""
    from app.pipeline.analyzer import FrameAnalyzer
    from app.pipeline.classify import make_classifier
    from app.pipeline.config import PipelineConfig
    from app.pipeline.detect import make_detector
    from app.pipeline.sources import open_source
    from app.pipeline.types import Frame

    config = PipelineConfig.for_method(method, **settings(overrides)).for_live()
    analyzer = FrameAnalyzer(config, make_detector(config), make_classifier(config.model))
    source = open_source(video)
    took = []
    wall0, cpu0 = time.perf_counter(), cpu_s()
    for frame in source:
        t = time.perf_counter()
        analyzer.process([Frame(frame.number, frame.image, frame.time_s)])
        took.append(1000 * (time.perf_counter() - t))
    wall, cpu = time.perf_counter() - wall0, cpu_s() - cpu0
    q = statistics.quantiles(took, n=100, method="inclusive")
    return {"frames": len(took), "wall_s": wall, "cpu_s": cpu, "p50_ms": q[49], "p95_ms": q[94], "max_ms": max(took)}


def stream_videos(videos: list[Path], overrides: list[str], within_ms: float | None = None) -> dict[str, float]:
    """Each video streamed in real time (its own frame rate) over the websocket to a ``groupmood
    serve`` of its own on 127.0.0.1, by the project's client (``groupmood stream``): frames sent,
    answered, answered from tracks, frames read, latency p50 / p95 / max from send to answer, the
    age of the readings answered (p95), and the answers' per-frame valence against the
    walkthrough's truth. ``within_ms``: the hello's ``answer_within_ms`` (None: the server's)."""
    from app.client.sources import FrameFeed
    from app.client.stream import StreamClient
    from benchmarks.load import Service
    from benchmarks.synth import Walkthrough

    if overrides:
        raise SystemExit("--stream runs the server's defaults: give no --set with it")
    sent = answered = tracks = reads = right = judged = 0
    latencies: list[float] = []
    stale: list[float] = []
    hello = {} if within_ms is None else {"answer_within_ms": within_ms}
    with tempfile.TemporaryDirectory() as tmp:
        service = Service(Path(tmp) / "data", nice=10)  # the worker's default priority
        try:
            for video in videos:
                notes: list[str] = []
                answers: list[dict[str, object]] = []
                client = StreamClient(service.url, hello=dict(hello), on_status=notes.append, on_answer=answers.append)
                summary = client.run(FrameFeed(str(video)))
                sent, answered, tracks = sent + summary.sent, answered + summary.answered, tracks + summary.from_tracks
                latencies += summary.latencies_ms
                frames = [a for a in answers if a.get("type") == "frame"]
                stale += [float(a["stale_s"]) for a in frames]  # type: ignore[arg-type]
                reads += len({a["read_frame"] for a in frames})
                truth = Walkthrough.read(video).frames if video.with_suffix(".json").exists() else []
                for a in frames:
                    number = int(a["frame"])  # type: ignore[call-overload]
                    if number <= len(truth) and truth[number - 1].valence is not None:
                        judged += 1
                        right += a["emotion"] == str(truth[number - 1].valence)
                for note in notes:
                    if "keep up" in note:
                        print(f"      {video.name}: {note}", flush=True)
        finally:
            service.stop()
    q = statistics.quantiles(latencies, n=100, method="inclusive") if len(latencies) > 1 else latencies * 99
    s95 = statistics.quantiles(stale, n=100, method="inclusive")[94] if len(stale) > 1 else max(stale, default=0.0)
    return {
        "sent": sent,
        "answered": answered,
        "tracks": tracks,
        "read": reads,
        "p50_ms": q[49],
        "p95_ms": q[94],
        "max_ms": max(latencies),
        "stale_p95_s": s95,
        "frame_valence_acc": right / judged if judged else float("nan"),
    }


def run_child(cmd: list[str]) -> dict[str, float]:
    """One measurement in a fresh process; adds the whole process's wall and CPU seconds."""
    cpu0, t0 = cpu_s(resource.RUSAGE_CHILDREN), time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    result["process_wall_s"] = time.perf_counter() - t0
    result["process_cpu_s"] = cpu_s(resource.RUSAGE_CHILDREN) - cpu0
    return result


def ours(mode: str, video: Path, method: str, overrides: list[str]) -> dict[str, float]:
    cmd = [sys.executable, "-m", "benchmarks.robot_speed", "--child", mode, str(video), "--method", method]
    return run_child(cmd + [f"--set={pair}" for pair in overrides])


def fer(video: Path, python: Path) -> dict[str, float]:
    r = run_child([str(python), str(Path(__file__).with_name("fer_reference.py")), str(video)])
    r["read"] = r.pop("read_s")
    r["decode"] = r.pop("decode_s")
    return r


def total(rows: list[dict[str, float]]) -> dict[str, float]:
    """Several videos' measurements as one: seconds and frames summed, per-frame rates re-weighted."""
    out: dict[str, float] = {}
    frames = sum(r["frames"] for r in rows)
    for key in rows[0]:
        if key.endswith("_ms"):
            out[key] = max(r[key] for r in rows) if key == "max_ms" else statistics.median(r[key] for r in rows)
        elif key in ("far_calls", "region_calls", "look_calls", "reads", "faces"):
            out[key] = sum(r[key] * r["frames"] for r in rows) / frames
        else:
            out[key] = sum(r[key] for r in rows)
    return out


def line(name: str, r: dict[str, float]) -> str:
    n = r["frames"]
    text = (
        f"  {name:<34} {n:>6.0f} frames  {n / r['wall_s']:6.1f} frames/s ({n / r['process_wall_s']:5.1f} whole process)"
        f"  CPU {1000 * r['cpu_s'] / n:5.1f} ms/frame ({1000 * r['process_cpu_s'] / n:5.1f} whole process)"
    )
    if "p95_ms" in r:
        return text + f"  per frame p50 {r['p50_ms']:.0f} ms, p95 {r['p95_ms']:.0f} ms, max {r['max_ms']:.0f} ms"
    if "reads" in r:
        counts = (
            f"far {r['far_calls']:.2f}, looks {r['look_calls']:.2f}, reads {r['reads']:.2f}, faces {r['faces']:.2f}"
        )
        text += f"\n      per frame: {counts}"
        if "classify" in r:
            wall = " ".join(f"{s} {1000 * r[s] / n:.1f}" for s in STAGES)
            cpu = " ".join(f"{s} {1000 * r[f'{s}_cpu'] / n:.1f}" for s in STAGES)
            text += f"\n      wall ms/frame: {wall}\n      CPU ms/frame:  {cpu}"
        return text
    return text + f"\n      ms/frame: decode {1000 * r['decode'] / n:.1f} read {1000 * r['read'] / n:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--videos", type=int, default=3, help="walkthroughs per frame rate (default 3: 9 groups)")
    parser.add_argument("--fps", type=float, nargs="+", default=[15.0, 30.0], help="walkthrough frame rates")
    parser.add_argument("--no-speed-video", action="store_true", help="skip benchmarks.speed's 1-minute video")
    parser.add_argument("--method", default="default")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a PipelineConfig override")
    parser.add_argument("--live", action="store_true", help="also frame by frame through the live engine")
    parser.add_argument(
        "--stream",
        action="store_true",
        help="also stream each video in real time over the websocket to a groupmood serve on 127.0.0.1",
    )
    parser.add_argument(
        "--stream-within",
        type=float,
        default=None,
        metavar="MS",
        help="with --stream: the hello's answer_within_ms (default the server's; 0: every frame waits for its reading)",
    )
    parser.add_argument(
        "--stages", action="store_true", help="also time each stage (a run of its own, the stages one after another)"
    )
    parser.add_argument("--no-fer", action="store_true", help="skip the FER package")
    parser.add_argument("--fer-python", type=Path, default=FER_PYTHON, help="the Python of FER's own virtualenv")
    parser.add_argument("--out", type=Path, default=OUT, help="where the videos are made and kept")
    parser.add_argument("--json", type=Path, default=None, help="also write every figure here")
    parser.add_argument("--child", nargs=2, metavar=("MODE", "VIDEO"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        mode, video = args.child[0], Path(args.child[1])
        if mode == "live":
            print(json.dumps(child_live(video, args.method, args.set)))
        else:
            print(json.dumps(child_recording(video, args.method, args.set, stages=mode == "stages")))
        return
    settings(args.set)  # a bad --set fails here
    if not args.no_fer and not args.fer_python.is_file():
        parser.error(f"--fer-python {args.fer_python}: not found; make it (see --help) or give --no-fer")
    sets: dict[str, list[Path]] = {
        f"walkthroughs {fps:g} fps": walk_videos(args.videos, fps, args.out) for fps in args.fps
    }
    if not args.no_speed_video:
        sets["speed video (faces 60-150 px, 30 fps)"] = [make_video(1.0, faces_dev(), args.out)]
    report: dict[str, dict[str, dict[str, float]]] = {}
    print(f"method {args.method}" + (f", {' '.join(args.set)}" if args.set else ""), flush=True)
    for name, videos in sets.items():
        print(f"{name}: {', '.join(v.name for v in videos)}", flush=True)
        rows = {"groupmood": total([ours("recording", v, args.method, args.set) for v in videos])}
        print(line("groupmood (recording)", rows["groupmood"]), flush=True)
        if args.stages:
            rows["stages"] = total([ours("stages", v, args.method, args.set) for v in videos])
            print(line("groupmood, stages one by one", rows["stages"]), flush=True)
        if not args.no_fer:
            rows["fer"] = total([fer(v, args.fer_python) for v in videos])
            print(line("FER package (Haar + mini-Xception)", rows["fer"]), flush=True)
            ratio = (rows["groupmood"]["frames"] / rows["groupmood"]["process_wall_s"]) / (
                rows["fer"]["frames"] / rows["fer"]["process_wall_s"]
            )
            cpu_ratio = rows["fer"]["process_cpu_s"] / rows["groupmood"]["process_cpu_s"]
            print(f"      groupmood / FER, whole process: {ratio:.2f}x by wall time, {cpu_ratio:.2f}x by CPU time")
        if args.live:
            rows["live"] = total([ours("live", v, args.method, args.set) for v in videos])
            print(line("groupmood (live, frame by frame)", rows["live"]), flush=True)
        if args.stream:
            r = stream_videos(videos, args.set, args.stream_within)
            rows["stream"] = r
            print(
                f"  {'websocket, real time':<34} {r['sent']:>6.0f} sent, {r['answered']:.0f} answered "
                f"({r['tracks']:.0f} from tracks, {r['read']:.0f} read), latency p50 {r['p50_ms']:.0f} ms, "
                f"p95 {r['p95_ms']:.0f} ms, max {r['max_ms']:.0f} ms; readings p95 {r['stale_p95_s']:.3f} s old; "
                f"per-frame valence {r['frame_valence_acc']:.1%}",
                flush=True,
            )
        report[name] = rows
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
