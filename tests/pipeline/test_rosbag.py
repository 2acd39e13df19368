"""ROS bags as a source: real bags written with rosbags' writers from the demo clip's frames."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.rosbag import RosBagSource, inspect_bag, measured_fps, raw_to_bgr
from app.pipeline.run import analyze
from app.pipeline.sources import SourceError, open_source
from tests.bags import DEMO_CLIP, ROOT, storage_file, video_frames, write_bag

TOPIC = "/pepper/camera/front/image_raw"


@pytest.fixture(scope="module")
def frames() -> list[np.ndarray]:
    return video_frames(limit=12)


def _mean_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


# (bag options, how far from the original frames the decoded frames may be: mean per channel)
FORMATS = [
    pytest.param({"ros": 1}, 0.0, id="ros1-bgr8"),
    pytest.param({"ros": 2, "encoding": "rgb8", "pad": 16}, 0.0, id="ros2-sqlite-rgb8-padded-step"),
    pytest.param({"ros": 2, "storage": "mcap", "kind": "jpeg"}, 3.0, id="ros2-mcap-jpeg"),
    pytest.param({"ros": 1, "kind": "png", "compress": True}, 0.0, id="ros1-lz4-chunks-png"),
    pytest.param({"ros": 1, "encoding": "yuv422", "pad": 8}, 3.0, id="ros1-yuv422-padded"),
    pytest.param({"ros": 2, "encoding": "yuyv"}, 3.0, id="ros2-yuyv"),
    pytest.param({"ros": 1, "encoding": "mono8", "pad": 3}, 30.0, id="ros1-mono8-odd-padding"),
    pytest.param({"ros": 2, "encoding": "mono16", "pad": 4}, 30.0, id="ros2-mono16-padded"),
]


@pytest.mark.parametrize(("options", "tolerance"), FORMATS)
def test_every_format_gives_every_frame_as_bgr(tmp_path: Path, frames, options, tolerance: float) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(tmp_path / ("run.bag" if options["ros"] == 1 else "run"), frames, **options)
    source = open_source(bag)
    got = list(source)
    assert [f.number for f in got] == list(range(1, len(frames) + 1))
    assert source.info.frames == len(frames)
    assert (source.info.width, source.info.height) == (640, 360)
    assert source.info.fps == pytest.approx(15.0, rel=1e-4)
    for frame, original in zip(got, frames, strict=True):
        assert frame.image.shape == original.shape and frame.image.dtype == np.uint8
        assert _mean_error(frame.image, original) <= tolerance
    if options.get("encoding", "").startswith("mono"):  # grey: the three channels are equal
        assert np.array_equal(got[0].image[..., 0], got[0].image[..., 2])


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_ros2_storage_file_alone_is_a_bag(tmp_path: Path, frames, storage: str) -> None:  # type: ignore[no-untyped-def]
    folder = write_bag(tmp_path / "run", frames, ros=2, storage=storage)
    lone = tmp_path / storage_file(folder).name
    storage_file(folder).rename(lone)
    got = list(open_source(lone))
    assert len(got) == len(frames)
    assert np.array_equal(got[5].image, frames[5])


def test_times_are_the_header_stamps_and_a_gap_stays_a_gap(tmp_path: Path, frames) -> None:  # type: ignore[no-untyped-def]
    # 10 fps, then the camera drops frames for 2.5 s, then 10 fps again
    stamps = [i / 10 for i in range(6)] + [3.0 + i / 10 for i in range(6)]
    source = open_source(write_bag(tmp_path / "gap.bag", frames, stamps_s=stamps))
    times = [f.time_s for f in source]
    assert times == pytest.approx(stamps, abs=1e-6)
    assert source.info.fps == pytest.approx(10.0, rel=1e-4)  # the median interval, not the gap


def test_header_stamps_not_the_bag_time(tmp_path: Path, frames) -> None:  # type: ignore[no-untyped-def]
    # the messages were recorded late (bag time) but stamped by the camera at 20 fps
    bag = write_bag(tmp_path / "late.bag", frames[:4], stamps_s=[0.0, 0.05, 0.1, 0.15], start_s=100.0)
    assert [f.time_s for f in open_source(bag)] == pytest.approx([0.0, 0.05, 0.1, 0.15], abs=1e-6)


def test_measured_fps_is_the_median_interval() -> None:
    ns = [0, 100, 200, 300, 5000, 5100]
    assert measured_fps([x * 1_000_000 for x in ns]) == pytest.approx(10.0)
    assert measured_fps([7]) is None


def test_image_transport_compressed_topic(tmp_path: Path, frames) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(tmp_path / "c.bag", frames[:3], kind="jpeg", topic="/camera/image_raw/compressed")
    source = RosBagSource(bag)
    assert source.topic.topic == "/camera/image_raw/compressed"
    assert len(list(source)) == 3


def test_several_image_topics_need_a_choice(tmp_path: Path, frames) -> None:  # type: ignore[no-untyped-def]
    extra = [("/camera/depth/image_raw", "image"), ("/chatter", "string")]
    bag = write_bag(tmp_path / "two.bag", frames[:5], extra_topics=extra)
    with pytest.raises(SourceError) as info:
        open_source(bag)
    reason = info.value.reason
    assert "2 image topics" in reason and "--topic" in reason
    assert f"{TOPIC} (sensor_msgs/Image, 5 messages)" in reason
    assert "/camera/depth/image_raw (sensor_msgs/Image, 1 messages)" in reason
    assert "/chatter" not in reason
    assert len(list(open_source(bag, topic=TOPIC))) == 5
    assert len(list(open_source(bag, topic="/camera/depth/image_raw"))) == 1
    with pytest.raises(SourceError, match="topic /chatter is std_msgs/msg/String"):
        open_source(bag, topic="/chatter")
    with pytest.raises(SourceError, match="no topic /nope in the bag"):
        open_source(bag, topic="/nope")


def test_no_image_topic_lists_what_there_is(tmp_path: Path, frames) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(tmp_path / "talk.bag", [], stamps_s=[], extra_topics=[("/chatter", "string")])
    with pytest.raises(SourceError, match=r"no image topic .* its topics: /chatter \(std_msgs/String, 1 messages\)"):
        open_source(bag)


def test_unknown_encoding_names_topic_and_encoding(tmp_path: Path, frames) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(tmp_path / "f.bag", frames[:2], encoding="mono8")
    _rewrite_encoding(bag, b"mono8", b"32FC1")
    with pytest.raises(SourceError) as info:
        open_source(bag)
    assert info.value.reason.startswith(f"topic {TOPIC}: unknown image encoding '32FC1'")
    assert "\n" not in str(info.value)


def test_a_corrupt_chunk_is_a_named_error(tmp_path: Path) -> None:
    many = video_frames(limit=40)
    bag = write_bag(tmp_path / "c.bag", many, kind="png", compress=True)
    data = bytearray(bag.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 4096] = b"\x00" * 4096
    bag.write_bytes(bytes(data))
    with pytest.raises(SourceError) as info:
        list(open_source(bag))
    assert str(bag) in str(info.value) and TOPIC in str(info.value)


def test_not_a_bag_at_all(tmp_path: Path) -> None:
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"this is not a bag" * 100)
    with pytest.raises(SourceError, match="not a readable ROS 1 bag"):
        open_source(fake)
    with pytest.raises(SourceError, match="--topic is for ROS bags"):
        open_source(DEMO_CLIP, topic="/x")


@pytest.mark.parametrize(
    ("encoding", "width", "step", "size", "message"),
    [
        ("bgr8", 4, 11, 44, "step 11"),  # step shorter than a row
        ("bgr8", 4, 12, 20, "needs more"),
        ("float", 4, 16, 64, "unknown image encoding 'float'"),
    ],
)
def test_raw_images_that_do_not_fit(encoding: str, width: int, step: int, size: int, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        raw_to_bgr(encoding, width, 4, step, np.zeros(size, np.uint8))


def test_bayer_and_big_endian_mono16() -> None:
    bayer = raw_to_bgr("bayer_rggb8", 4, 4, 4, np.full(16, 200, np.uint8))
    assert bayer.shape == (4, 4, 3)
    big = raw_to_bgr("mono16", 2, 1, 4, np.frombuffer(np.array([0x1234, 0xFF00], ">u2").tobytes(), np.uint8), True)
    assert big[0, :, 0].tolist() == [0x12, 0xFF]


def test_inspect_lists_topics_types_counts(tmp_path: Path, frames, capsys) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(tmp_path / "i", frames[:6], ros=2, storage="mcap", extra_topics=[("/chatter", "string")])
    info = inspect_bag(bag)
    assert info.format == "ROS 2 bag folder" and info.messages == 7
    assert info.duration_s == pytest.approx(5 / 15, abs=1e-3)
    assert main(["inspect", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "7 messages, 0.3 s" in out
    assert f"* {TOPIC}" in out and "sensor_msgs/msg/Image" in out and "/chatter" in out


@pytest.mark.slow
def test_raw_bgr8_bag_gives_exactly_the_video_files_results(tmp_path: Path) -> None:
    """The same frames through the real engine, from the mp4 and from a bag: the same analysis."""
    clip = video_frames()
    assert len(clip) == 72
    video = open_source(DEMO_CLIP)
    fps = video.info.fps
    assert fps
    bag = write_bag(tmp_path / "clip.bag", clip, stamps_s=[i / fps for i in range(len(clip))])
    config = PipelineConfig.for_method("default")
    detector, classifier = make_detector(config), make_classifier(config.model)
    from_video = analyze(video, config, detector, classifier)
    from_bag = analyze(open_source(bag), config, make_detector(config), classifier)
    assert len(from_bag.frames) == len(from_video.frames) == 72
    for a, b in zip(from_bag.frames, from_video.frames, strict=True):
        assert b.time_s is not None and a.time_s == pytest.approx(b.time_s, abs=1e-6)
        # between detections a face's box is predicted from the frame times, which agree to 1e-6 s
        assert a.detected_area == pytest.approx(b.detected_area, rel=1e-6)
        assert replace(a, time_s=None, detected_area=0.0) == replace(b, time_s=None, detected_area=0.0)
    assert from_bag.scenes == from_video.scenes
    assert from_bag.emotion == from_video.emotion
    assert from_bag.source.fps == pytest.approx(fps, rel=1e-4)


def test_cli_analyze_bag_and_errors_exit_2(tmp_path: Path, frames) -> None:  # type: ignore[no-untyped-def]
    bag = write_bag(tmp_path / "two.bag", frames[:8], extra_topics=[("/camera/other", "image")])
    env_cmd = [sys.executable, "-m", "app.cli"]

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*env_cmd, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)

    ok = run("analyze", str(bag), "--topic", TOPIC, "--quiet", "--json", str(tmp_path / "a.json"))
    assert ok.returncode == 0, ok.stderr
    assert "two.bag: 8 frames, 640x360, 15.00 fps" in ok.stdout
    several = run("analyze", str(bag), "--quiet")
    assert several.returncode == 2
    assert several.stderr.count("\n") == 1 and "2 image topics, choose one with --topic" in several.stderr
    wrong = run("analyze", str(bag), "--topic", "/x", "--quiet")
    assert wrong.returncode == 2 and "no topic /x" in wrong.stderr and "Traceback" not in wrong.stderr
    listed = run("inspect", str(bag))
    assert listed.returncode == 0 and "2 image topics: choose one with --topic" in listed.stdout
    not_bag = run("inspect", str(DEMO_CLIP))
    assert not_bag.returncode == 2 and "not a ROS bag" in not_bag.stderr


def _rewrite_encoding(bag: Path, old: bytes, new: bytes) -> None:
    """Rewrite a ROS 1 bag with every message's encoding string (length-prefixed) replaced."""
    import struct

    from rosbags.rosbag1 import Reader, Writer

    before, after = struct.pack("<I", len(old)) + old, struct.pack("<I", len(new)) + new
    tmp = bag.with_suffix(".tmp.bag")
    with Reader(bag) as reader, Writer(tmp) as writer:
        conns = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in reader.connections
        }
        for c, ts, raw in reader.messages():
            writer.write(conns[c.id], ts, raw.replace(before, after, 1))
    tmp.replace(bag)
