"""Static files sent gzip-compressed to browsers that accept it, each compressed once per process and
kept in memory (plotly.min.js is 4.8 MB raw, 1.4 MB gzipped; the vendored API docs' scripts 2.7 MB).
Responses that are compressed already pass through ``GZipMiddleware`` untouched."""

from __future__ import annotations

import gzip
import os
import threading
from pathlib import Path

from starlette.datastructures import Headers
from starlette.responses import FileResponse, Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

#: what is worth compressing (JPEG, PNG and fonts are compressed already)
COMPRESSIBLE = ("text/", "application/javascript", "application/json", "image/svg+xml")
#: smaller files are sent as they are
MIN_BYTES = 1024
#: compressed files kept, at most (the static folder and plotly hold fewer)
MAX_FILES = 64

_cache: dict[tuple[str, int, int], bytes] = {}
_lock = threading.Lock()


def _gzipped(path: Path, stat: os.stat_result) -> bytes:
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    with _lock:
        hit = _cache.get(key)
    if hit is None:
        hit = gzip.compress(path.read_bytes(), compresslevel=6, mtime=0)
        with _lock:
            if len(_cache) >= MAX_FILES:
                _cache.pop(next(iter(_cache)))
            _cache[key] = hit
    return hit


def accepts_gzip(headers: Headers) -> bool:
    return "gzip" in headers.get("accept-encoding", "").lower()


def compressed_response(response: FileResponse, path: Path, stat: os.stat_result, headers: Headers) -> Response:
    """``response`` (a FileResponse of ``path``) as gzip when the browser takes it and it is worth it."""
    media = response.media_type or ""
    if response.status_code != 200 or stat.st_size < MIN_BYTES or not media.startswith(COMPRESSIBLE):
        return response
    if not accepts_gzip(headers):
        response.headers.append("vary", "Accept-Encoding")
        return response
    body = _gzipped(path, stat)
    out = Response(body, status_code=200, media_type=media)
    for name in ("etag", "last-modified", "cache-control"):
        if name in response.headers:
            out.headers[name] = response.headers[name]
    out.headers["content-encoding"] = "gzip"
    out.headers["vary"] = "Accept-Encoding"
    return out


class CompressedStaticFiles(StaticFiles):
    def file_response(
        self, full_path: str | os.PathLike[str], stat_result: os.stat_result, scope: Scope, status_code: int = 200
    ) -> Response:
        response = super().file_response(full_path, stat_result, scope, status_code)
        if not isinstance(response, FileResponse):  # 304 Not Modified
            return response
        return compressed_response(response, Path(full_path), stat_result, Headers(scope=scope))
