"""``groupmood stream``: a robot's camera (or a file, a camera URL, a ROS bag) to a groupmood server."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("stream", help="stream a camera, a video or a ROS bag to a groupmood server")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    raise NotImplementedError
