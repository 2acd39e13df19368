"""Memory the worker gives back after live streams. Each stream runs in its own thread, and glibc
gives each thread its own malloc arena (up to 8 per core): the frames, detector and model buffers
a stream freed stayed in its arena, so the worker grew with every burst of streams (measured:
344 MB -> 535 MB -> 589 MB after two rounds of 20). Fewer arenas, and a trim when a stream ends,
bring it back to its baseline (benchmarks/hardening.py measures it)."""

from __future__ import annotations

import ctypes
import logging

log = logging.getLogger("groupmood.worker")

#: mallopt's parameter number for the arena limit (glibc malloc.h)
M_ARENA_MAX = -8


def _libc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:  # not glibc (musl, macOS): nothing to tune
        return None
    return libc if hasattr(libc, "malloc_trim") and hasattr(libc, "mallopt") else None


def limit_arenas(arenas: int) -> None:
    """At most ``arenas`` malloc arenas for the threads to come (0: glibc's default)."""
    libc = _libc()
    if libc is not None and arenas > 0 and not libc.mallopt(M_ARENA_MAX, arenas):
        log.warning("could not limit malloc arenas to %s", arenas)


def give_back() -> None:
    """Return the free memory of every arena to the system (after a live stream ended)."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)
