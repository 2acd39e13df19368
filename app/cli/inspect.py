"""``groupmood inspect``: what a ROS bag holds (topics, types, message counts, duration)."""

from __future__ import annotations

import argparse
from pathlib import Path

INSPECT_EPILOG = """\
examples:
  groupmood inspect run.bag                 # ROS 1
  groupmood inspect rosbag2_2024_05_01/     # a ROS 2 bag folder (or its .db3 / .mcap file)

Image topics (sensor_msgs/Image, sensor_msgs/CompressedImage) are marked with *; give one to
`groupmood analyze run.bag --topic TOPIC` when the bag has several.
"""


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "inspect",
        help="list the topics of a ROS bag (types, message counts, duration)",
        description="List a ROS bag's topics with their message types and counts, and its duration.",
        epilog=INSPECT_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("bag", type=Path, help="ROS 1 .bag, ROS 2 bag folder, .db3 or .mcap file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from app.pipeline.rosbag import inspect_bag, is_bag
    from app.pipeline.sources import SourceError

    if not is_bag(args.bag):
        raise SourceError(args.bag, "not a ROS bag (expected .bag, .db3, .mcap or a ROS 2 bag folder)")
    info = inspect_bag(args.bag)
    print(f"{info.path}: {info.format}, {info.messages} messages, {info.duration_s:.1f} s")
    width = max([len(t.topic) for t in info.topics] + [5])
    types = max([len(t.msgtype) for t in info.topics] + [4])
    print(f"  {'topic':<{width}}  {'type':<{types}}  {'messages':>8}")
    for t in info.topics:
        mark = "*" if t.is_image else " "
        print(f"{mark} {t.topic:<{width}}  {t.msgtype:<{types}}  {t.count:>8}")
    images = info.image_topics
    if not images:
        print("no image topic: nothing groupmood can analyse")
    elif len(images) > 1:
        print(f"{len(images)} image topics: choose one with --topic")
    return 0
