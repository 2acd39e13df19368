"""A robot-side client for the groupmood live stream (no model imports: it runs on the robot).

from app.client import FrameFeed, StreamClient

def react(event):  # scene_started, scene_ended, emotion_changed
    ...

StreamClient("http://server:8000", on_event=react).run(FrameFeed("0"))
"""

from app.client.sources import Encoding, FrameFeed, TimedFrame
from app.client.stream import StreamClient, StreamError, StreamSummary, describe, stream_url

__all__ = [
    "Encoding",
    "FrameFeed",
    "StreamClient",
    "StreamError",
    "StreamSummary",
    "TimedFrame",
    "describe",
    "stream_url",
]
