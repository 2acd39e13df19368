"""How a route's blocking work runs: a plain ``def`` endpoint runs whole in one worker thread, and
its database session is closed before it leaves that thread.

FastAPI alone would run such an endpoint in a thread, then hop to a thread again to validate its
response, while the request's session still held its pooled connection. Under load that is a
deadlock: every worker thread waits for a connection, and every connection is held by a request
that waits for a thread to validate its response (broken only by the pool's 30 s time-out). It is
also one more hand-over of the GIL per request. Here the endpoint and the session's close share
one thread call; the response is validated on the event loop, where no connection is held.

An endpoint that needs its session after it returns (a streamed body) opens its own session in
the stream, as ``GET /recordings/{id}/frames`` does, and reads what it can in its own thread first
(:func:`whole_or_streamed`): each further piece of a streamed body is one more thread hop.

A :func:`quick` read (small, bounded work: a page of rows and its JSON) skips the thread when the
database is SQLite (``Settings.inline_reads``): it runs on the event loop. Python's sqlite3 lets go
of the GIL at every row it steps, and a thread that has to take it back from a busy event loop
pays for that; reads on the loop used half the CPU (30 readers: 3.6-4.0 ms a request against 7.2,
docs/benchmarks/hardening.md). A SQLite read on a local disk does not wait for writers (WAL).
PostgreSQL's reads wait on the network, so there they keep their thread.
"""

from __future__ import annotations

import functools
import inspect
import itertools
from collections.abc import Callable, Coroutine, Iterator
from typing import Any, TypeVar

from fastapi import Request
from fastapi.routing import APIRoute
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.responses import Response, StreamingResponse

#: a body up to this size is read whole in the endpoint's thread and sent as one response
WHOLE_BODY_BYTES = 1 << 20


#: the hidden parameter through which a quick read gets its request (to see app.state.inline_reads)
_REQUEST = "groupmood_request_"
_QUICK = "__groupmood_quick__"

E = TypeVar("E", bound=Callable[..., Any])


def quick(endpoint: E) -> E:
    """Mark a plain-function read whose work is small and bounded (runs on the loop on SQLite)."""
    setattr(endpoint, _QUICK, True)
    return endpoint


def in_one_thread(endpoint: Callable[..., Any]) -> Callable[..., Coroutine[Any, Any, Any]]:
    """``endpoint`` (a plain function) as a coroutine that runs it in a worker thread (a
    :func:`quick` one on the loop when the app reads inline) and closes the sessions it was given
    there, whether it returned or raised."""
    inline_ok = getattr(endpoint, _QUICK, False)

    def call(kwargs: dict[str, Any]) -> Any:
        try:
            return endpoint(**kwargs)
        finally:
            for value in kwargs.values():
                if isinstance(value, Session):
                    value.close()  # back to the pool now, not after the response is validated

    # the endpoint's own parameters, their annotations resolved in its module (FastAPI reads the
    # signature for dependency injection; the wrapper's module could not resolve them)
    signature = inspect.signature(endpoint, eval_str=True)
    own = next((p.name for p in signature.parameters.values() if p.annotation is Request), None)
    if inline_ok and own is None:  # FastAPI hands the request to one parameter only: add one if none
        hidden = inspect.Parameter(_REQUEST, inspect.Parameter.KEYWORD_ONLY, annotation=Request)
        signature = signature.replace(parameters=[*signature.parameters.values(), hidden])

    @functools.wraps(endpoint)
    async def run(**kwargs: Any) -> Any:
        request: Request | None = kwargs.get(own) if own else kwargs.pop(_REQUEST, None)
        if inline_ok and request is not None and request.app.state.inline_reads:
            return call(kwargs)
        return await run_in_threadpool(call, kwargs)

    run.__signature__ = signature  # type: ignore[attr-defined]
    return run


class ThreadedRoute(APIRoute):
    """An APIRoute whose plain-function endpoint runs through :func:`in_one_thread`."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        if not inspect.iscoroutinefunction(endpoint):
            endpoint = in_one_thread(endpoint)
        super().__init__(path, endpoint, **kwargs)


def whole_or_streamed(body: Iterator[bytes], media_type: str, *, whole_bytes: int = WHOLE_BODY_BYTES) -> Response:
    """``body`` as one response when it ends within ``whole_bytes`` (read here, in the endpoint's
    thread), else streamed: what was read first, then the rest, a piece at a time."""
    read: list[bytes] = []
    size = 0
    for piece in body:
        read.append(piece)
        size += len(piece)
        if size > whole_bytes:
            return StreamingResponse(itertools.chain(read, body), media_type=media_type)
    return Response(b"".join(read), media_type=media_type)
