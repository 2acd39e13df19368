"""The first message of a live stream, checked field by field (the web process and the worker both
check it: a bad hello is one clear error message, never a crash of the live session)."""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

#: C0 controls (NUL, newline, tab, ...), DEL and C1 controls: no name, title or filter holds one
#: (a NUL is a 500 on PostgreSQL); refused here and, by app/api/edge.py, in the REST API
CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
#: the REST API's limits: titles are cut at 300 characters there, site and robot names at 200
MAX_TITLE_CHARS = 300
MAX_NAME_CHARS = 200
MAX_FPS = 1000.0
MAX_BETA = 1000
METHODS = ("default", "paper")
DETECTORS = ("yunet", "haar")
FUSIONS = ("predominant", "area", "mean")
MAX_SMOOTH_S = 30.0
MAX_WITHIN_MS = 10_000.0
KEYS = (
    "site",
    "robot",
    "fps",
    "beta",
    "method",
    "title",
    "detector",
    "fusion",
    "model",
    "smooth_tau_s",
    "resume",
    "test",
    "answer_within_ms",
)


#: the hello's fields that set the engine (the others say where the stream comes from)
ENGINE_KEYS = ("beta", "detector", "fusion", "model", "smooth_tau_s")


class HelloError(ValueError):
    """A hello the stream cannot start with; the message names the field and what it must be."""


@dataclass(frozen=True, slots=True)
class Hello:
    #: where the robot is (the dashboard's site filter and History group by it)
    site: str | None = None
    #: which robot streams (shown on the Live page and stored with the recording)
    robot: str | None = None
    #: the recording's title
    title: str | None = None
    #: the camera's frame rate, for the frame times (default: the times the frames arrive)
    fps: float | None = None
    #: frames per block of the scene algorithm (the paper's β; default 10)
    beta: int | None = None
    #: the engine's method: default, or paper (Quiroz et al. 2022)
    method: str = "default"
    #: the face detector: yunet, or haar (Viola-Jones)
    detector: str | None = None
    #: how a frame's faces make its emotion: predominant, area or mean
    fusion: str | None = None
    #: an emotion model by name (bundled, registered, or an ensemble a+b; never a path)
    model: str | None = None
    #: the forward smoothing's time constant in seconds (0: off)
    smooth_tau_s: float | None = None
    #: the recording id of an earlier ``ready``: continue that recording after the stream broke
    resume: int | None = None
    #: a test stream (the camera page's try-out): stored excluded from history and site comparisons
    test: bool = False
    #: how long a frame may wait for its reading before it is answered from the tracks, in ms
    #: (0: always wait for it: a client that sends a frame only once the last is answered);
    #: default the server's GROUPMOOD_LIVE_ANSWER_WITHIN_MS
    answer_within_ms: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def engine_settings(self) -> dict[str, Any]:
        """The fields that are engine settings (PipelineConfig's names), as the hello set them."""
        return {k: getattr(self, k) for k in ENGINE_KEYS}


def _text(hello: dict[str, Any], key: str, limit: int) -> str | None:
    value = hello.get(key)
    if value is None:
        return None
    if not isinstance(value, str):
        raise HelloError(f"{key} must be a string of at most {limit} characters, not {type(value).__name__}")
    if len(value) > limit:
        raise HelloError(f"{key} is {len(value)} characters long; at most {limit}")
    control = CONTROL.search(value)
    if control is not None:
        raise HelloError(f"{key} contains a control character ({control.group()!r}); remove it")
    return value.strip() or None


def _choice(hello: dict[str, Any], key: str, allowed: tuple[str, ...]) -> str | None:
    value = hello.get(key)
    if value is None:
        return None
    if value not in allowed:
        raise HelloError(f"{key} must be one of {', '.join(allowed)}")
    return str(value)


def _fps(value: Any) -> float | None:
    if value is None:
        return None
    # the range first: NaN fails it, and math.isfinite(10**400) would raise OverflowError
    if not _is_number(value) or not 0 < value <= MAX_FPS:
        raise HelloError(f"fps must be a finite number above 0 and at most {MAX_FPS:g}")
    return float(value)


def _beta(value: Any) -> int | None:
    if value is None:
        return None
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_BETA:
        raise HelloError(f"beta must be a whole number of frames from 1 to {MAX_BETA}")
    return value


def _model(hello: dict[str, Any], registry: Path | None) -> str | None:
    from app.pipeline.models import ModelError, check_model_name

    name = _text(hello, "model", MAX_NAME_CHARS)
    if name is None:
        return None
    try:
        check_model_name(name, registry)
    except ModelError as exc:
        raise HelloError(f"model: {exc}") from None
    return name


def _smooth(value: Any) -> float | None:
    if value is None:
        return None
    if not _is_number(value) or not 0 <= value <= MAX_SMOOTH_S:
        raise HelloError(f"smooth_tau_s must be a number of seconds from 0 (off) to {MAX_SMOOTH_S:g}")
    return float(value)


def _within(value: Any) -> float | None:
    if value is None:
        return None
    if not _is_number(value) or not 0 <= value <= MAX_WITHIN_MS:
        raise HelloError(f"answer_within_ms must be a number of ms from 0 (wait for each reading) to {MAX_WITHIN_MS:g}")
    return float(value)


def _resume(value: Any) -> int | None:
    if value is None:
        return None
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value < 2**31:
        raise HelloError("resume must be the recording id the server gave in its ready message")
    return value


def _flag(hello: dict[str, Any], key: str) -> bool:
    value = hello.get(key, False)
    if not isinstance(value, bool):
        raise HelloError(f"{key} must be true or false, not {type(value).__name__}")
    return value


def check_hello(hello: Any, registry: Path | None = None) -> Hello:
    """The hello's fields checked; ``model`` by name only (bundled, or registered in ``registry``,
    default the data folder's models/)."""
    if not isinstance(hello, dict):
        raise HelloError("the first message must be a JSON object")
    unknown = set(hello) - set(KEYS)
    if unknown:
        raise HelloError(f"unknown fields {sorted(unknown)}; allowed: {sorted(KEYS)}")
    return Hello(
        site=_text(hello, "site", MAX_NAME_CHARS),
        robot=_text(hello, "robot", MAX_NAME_CHARS),
        title=_text(hello, "title", MAX_TITLE_CHARS),
        fps=_fps(hello.get("fps")),
        beta=_beta(hello.get("beta")),
        method=_choice(hello, "method", METHODS) or "default",
        detector=_choice(hello, "detector", DETECTORS),
        fusion=_choice(hello, "fusion", FUSIONS),
        model=_model(hello, registry),
        smooth_tau_s=_smooth(hello.get("smooth_tau_s")),
        resume=_resume(hello.get("resume")),
        test=_flag(hello, "test"),
        answer_within_ms=_within(hello.get("answer_within_ms")),
    )


def _no_constant(name: str) -> Any:
    raise HelloError(f"{name} is not a JSON number")


def parse_hello(text: str, registry: Path | None = None) -> Hello:
    """The hello from its JSON text (NaN and Infinity, which Python's json takes, are refused)."""
    try:
        hello = json.loads(text, parse_constant=_no_constant)
    except HelloError:
        raise
    except (ValueError, RecursionError):
        raise HelloError("the first message must be JSON") from None
    return check_hello(hello, registry)


def finite_number(value: Any) -> float | None:
    """A client timestamp as a finite number, or None (it is echoed into JSON answers)."""
    if not _is_number(value) or not -1e300 < value < 1e300:
        return None
    return float(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
