"""The analysis engine: pure, typed stages from frames to scenes.

Nothing here imports web or database code; the CLI, the worker and the live stream all call
:func:`app.pipeline.run.analyze` or :class:`app.pipeline.run.FrameAnalyzer`.
"""
