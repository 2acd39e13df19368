"""The analysis engine: pure, typed stages from frames to scenes.

Nothing here imports web or database code; the CLI, the worker and the live stream all call
:func:`app.pipeline.run.analyze` or :class:`app.pipeline.analyzer.FrameAnalyzer`.
"""

import os

# FFmpeg's own log lines ("moov atom not found") would bypass the engine's one-line errors;
# OpenCV reads this before it first opens a video.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
