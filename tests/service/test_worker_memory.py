"""The worker gives back the memory of live streams once they end: after a burst of parallel streams
its RSS is back within 10% of its baseline (one stream's worth, models loaded). Before the fix,
every stream's thread kept its freed memory in its own malloc arena (app/worker/memory.py). The
burst is 16 streams at once, more than the web process's 6 executor threads: a stream that held
one of them while it lasted once left no thread to send frames, and none of the 16 ended."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from benchmarks.hardening import worker_memory
from tests.service.serve_process import ServeProcess


@pytest.fixture
def serve(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServeProcess]:
    s = ServeProcess(tmp_path_factory.mktemp("memory") / "data", GROUPMOOD_MAX_LIVE_STREAMS="16").start()
    yield s
    s.stop()


def test_worker_memory_comes_back_after_a_burst_of_streams(serve: ServeProcess) -> None:
    (baseline, *after), closed = worker_memory(serve, streams=16, rounds=1, frames_each=10)
    assert closed == [16], "every stream of the burst ends with every frame answered"
    assert max(after) <= baseline * 1.10, f"worker RSS {baseline:.0f} MB -> {', '.join(f'{mb:.0f}' for mb in after)}"
