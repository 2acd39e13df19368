"""Streaming multipart uploads: to a temporary file under the data dir, with a size limit that
holds with or without Content-Length, a read time-out, a content signature check, and nothing left
on failure. A malformed body (bad boundary, broken headers, no closing boundary) is a 400."""

from __future__ import annotations

import asyncio
import logging
import os
import secrets
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fastapi import HTTPException, Request, status
from python_multipart.exceptions import FormParserError
from python_multipart.multipart import MultipartParser, parse_options_header
from starlette.requests import ClientDisconnect

log = logging.getLogger("groupmood.upload")

MAX_FIELD_BYTES = 4096
#: RFC 2046: a boundary is 1 to 70 characters
MAX_BOUNDARY_CHARS = 70
#: longest accepted header line of a part (a 5,000-character file name is refused, not parsed)
MAX_PART_HEADER_BYTES = 2048
MAX_FILENAME_CHARS = 300


class UploadTooLarge(Exception):
    pass


#: ROS bags, by their first bytes -> the suffix the engine opens them by. A ROS 2 bag folder is
#: uploaded as its one storage file (.db3 or .mcap): the engine reads it without metadata.yaml.
BAG_SIGNATURES = {b"#ROSBAG V2.0\n": "bag", b"SQLite format 3\x00": "db3", b"\x89MCAP0\r\n": "mcap"}
BAG_KINDS = frozenset(BAG_SIGNATURES.values())


def sniff_video(head: bytes) -> str | None:
    """The container named by a file's first bytes (a video or a ROS bag), or None if we know none."""
    for magic, kind in BAG_SIGNATURES.items():
        if head.startswith(magic):
            return kind
    if len(head) >= 12 and head[4:8] == b"ftyp":
        return "mp4"  # MP4, MOV, 3GP, M4V
    if len(head) >= 8 and head[4:8] in (b"moov", b"mdat", b"wide", b"free", b"skip"):
        return "mov"
    if head.startswith(b"\x1a\x45\xdf\xa3"):
        return "mkv"  # Matroska, WebM
    if head.startswith(b"RIFF") and head[8:12] == b"AVI ":
        return "avi"
    if head.startswith(b"\x30\x26\xb2\x75\x8e\x66\xcf\x11"):
        return "wmv"
    if head.startswith(b"FLV"):
        return "flv"
    if head.startswith(b"\x00\x00\x01\xba") or head.startswith(b"\x00\x00\x01\xb3"):
        return "mpg"
    if len(head) > 188 and head[0] == 0x47 and head[188] == 0x47:
        return "ts"
    if head.startswith(b"OggS"):
        return "ogv"
    return None


@dataclass
class ParsedUpload:
    path: Path | None = None
    filename: str = ""
    size: int = 0
    head: bytes = b""
    fields: dict[str, str] = field(default_factory=dict)


class _Receiver:
    """python-multipart callbacks: the ``file`` part goes to disk, other parts are small fields."""

    def __init__(self, tmp_dir: Path, limit: int) -> None:
        self.tmp_dir, self.limit = tmp_dir, limit
        self.result = ParsedUpload()
        self._header_field = b""
        self._header_value = b""
        self._headers: dict[bytes, bytes] = {}
        self._name = ""
        self._value = bytearray()
        self._file: Any = None
        self.complete = False  # the closing boundary was seen

    def callbacks(self) -> dict[str, Any]:
        return {
            "on_part_begin": self._part_begin,
            "on_header_field": lambda d, s, e: setattr(self, "_header_field", self._header_field + d[s:e]),
            "on_header_value": lambda d, s, e: setattr(self, "_header_value", self._header_value + d[s:e]),
            "on_header_end": self._header_end,
            "on_headers_finished": self._headers_finished,
            "on_part_data": self._data,
            "on_part_end": self._part_end,
            "on_end": lambda: setattr(self, "complete", True),
        }

    def _part_begin(self) -> None:
        self._headers, self._name, self._value = {}, "", bytearray()

    def _header_end(self) -> None:
        self._headers[self._header_field.lower()] = self._header_value
        self._header_field, self._header_value = b"", b""

    def _headers_finished(self) -> None:
        _, params = parse_options_header(self._headers.get(b"content-disposition", b""))
        self._name = params.get(b"name", b"").decode("utf-8", "replace")
        if self._name == "file" and self._file is None:
            self.result.filename = params.get(b"filename", b"").decode("utf-8", "replace")
            if len(self.result.filename) > MAX_FILENAME_CHARS:
                raise _malformed(f"the file name is longer than {MAX_FILENAME_CHARS} characters")
            path = self.tmp_dir / f".upload-{secrets.token_hex(8)}"
            self.result.path = path
            self._file = path.open("wb")

    def _data(self, data: bytes, start: int, end: int) -> None:
        chunk = data[start:end]
        if self._name == "file" and self._file is not None and not self._file.closed:
            self.result.size += len(chunk)
            if self.result.size > self.limit:
                raise UploadTooLarge
            if len(self.result.head) < 512:
                self.result.head += chunk[: 512 - len(self.result.head)]
            self._file.write(chunk)
        else:
            self._value += chunk
            if len(self._value) > MAX_FIELD_BYTES:
                raise HTTPException(status.HTTP_400_BAD_REQUEST, f"form field {self._name!r} is too long")

    def _part_end(self) -> None:
        if self._name == "file" and self._file is not None:
            self._file.close()
        elif self._name:
            self.result.fields[self._name] = self._value.decode("utf-8", "replace")

    def discard(self) -> None:
        if self._file is not None and not self._file.closed:
            self._file.close()
        if self.result.path is not None:
            self.result.path.unlink(missing_ok=True)


def _malformed(reason: str) -> HTTPException:
    return HTTPException(status.HTTP_400_BAD_REQUEST, f"malformed multipart body: {reason}")


def _boundary(content_type_header: str) -> bytes:
    content_type, params = parse_options_header(content_type_header)
    if content_type != b"multipart/form-data" or b"boundary" not in params:
        raise HTTPException(
            status.HTTP_415_UNSUPPORTED_MEDIA_TYPE, "send the video as multipart/form-data, field 'file'"
        )
    boundary = params[b"boundary"]
    if not 1 <= len(boundary) <= MAX_BOUNDARY_CHARS:
        raise _malformed(f"the boundary must be 1 to {MAX_BOUNDARY_CHARS} characters (RFC 2046), not {len(boundary)}")
    return boundary


def _reason(exc: FormParserError) -> str:
    reason = str(exc).rstrip(".")
    if "header size" in reason:
        return (
            f"a part header is longer than {MAX_PART_HEADER_BYTES} bytes "
            f"(file names are limited to {MAX_FILENAME_CHARS} characters)"
        )
    return reason


async def _chunks(request: Request, timeout_s: float, total_s: float) -> Any:
    """The body's chunks; a client that sends nothing for ``timeout_s``, or has not sent the whole
    body ``total_s`` after it began, gets 408 (a byte every few seconds never ends otherwise)."""
    stream = request.stream().__aiter__()
    deadline = time.monotonic() + total_s
    while True:
        left = deadline - time.monotonic()
        try:
            chunk = await asyncio.wait_for(anext(stream), min(timeout_s, max(left, 0.0)))
        except StopAsyncIteration:
            return
        except TimeoutError:
            if left <= timeout_s:
                reason = f"the upload took longer than {total_s:g} s (GROUPMOOD_UPLOAD_TIMEOUT_S)"
            else:
                reason = f"the upload stalled: no data for {timeout_s:g} s (GROUPMOOD_BODY_TIMEOUT_S)"
            raise HTTPException(
                status.HTTP_408_REQUEST_TIMEOUT, f"{reason}; send it again", headers={"Connection": "close"}
            ) from None
        yield chunk


async def receive_upload(
    request: Request, *, tmp_dir: Path, limit_bytes: int, timeout_s: float = 30.0, total_s: float = 1800.0
) -> ParsedUpload:
    """Parse a multipart body as it arrives. Raises 413 as soon as the file passes ``limit_bytes``,
    408 when the body stalls for ``timeout_s`` or is not all there after ``total_s``, 400 when it
    is malformed or cut short."""
    boundary = _boundary(request.headers.get("content-type", ""))
    declared = request.headers.get("content-length")
    too_large = HTTPException(
        status.HTTP_413_CONTENT_TOO_LARGE,
        f"the upload is larger than the limit of {limit_bytes // (1024 * 1024)} MB",
    )
    if declared and declared.isdigit() and int(declared) > limit_bytes + 64 * 1024:
        raise too_large
    tmp_dir.mkdir(parents=True, exist_ok=True)
    receiver = _Receiver(tmp_dir, limit_bytes)
    try:
        parser = MultipartParser(boundary, receiver.callbacks(), max_header_size=MAX_PART_HEADER_BYTES)
        async for chunk in _chunks(request, timeout_s, total_s):
            parser.write(chunk)
        parser.finalize()
        if not receiver.complete:
            raise _malformed(f"it ends without its closing boundary (--{boundary.decode('latin-1')}--); cut short?")
    except UploadTooLarge:
        receiver.discard()
        raise too_large from None
    except FormParserError as exc:  # MultipartParseError and the parser's other refusals
        receiver.discard()
        raise _malformed(_reason(exc)) from None
    except ClientDisconnect:  # one line, not a traceback: clients do go away
        receiver.discard()
        log.warning("upload cut: the client went away after %s bytes of the file", receiver.result.size)
        raise HTTPException(status.HTTP_400_BAD_REQUEST, "the client went away before the upload ended") from None
    except BaseException:  # 400/408, client went away: leave nothing behind
        receiver.discard()
        raise
    result = receiver.result
    if result.path is None:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, "the form has no 'file' field with a video")
    if result.size == 0:
        receiver.discard()
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, "the uploaded file is empty")
    return result


def store_upload(upload: ParsedUpload, uploads_dir: Path, kind: str) -> Path:
    """Move a checked upload to its generated, final name."""
    assert upload.path is not None
    final = uploads_dir / f"{secrets.token_hex(12)}.{kind}"
    os.replace(upload.path, final)
    return final
