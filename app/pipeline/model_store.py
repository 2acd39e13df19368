"""The models a user can pick from: the bundled ones and those registered in the registry folder.

A registered model is ``NAME.pt`` (a trained network, ``groupmood.model/1``, or a site adapter,
``groupmood.adapter/1``) with ``NAME.json`` beside it: ``{"kind": "trained"|"adapted", "parent",
"site", "created_at", "score", "labels", "recordings"}``. No torch here (the web process lists
models): only writing an adapter loads it.
"""

from __future__ import annotations

import hashlib
import json
import re
import unicodedata
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from app.pipeline.assets import FACEAPI_FT, FACEAPI_MANIFEST, FACEREC_FT, MINIXCEPTION_FT, MINIXCEPTION_WEIGHTS
from app.pipeline.models import BUNDLED, CHOICES, REGISTERED_NAME, ModelError

#: the files of each bundled model, for its size (face-api's weights sit beside its manifest)
_BUNDLED_FILES: dict[str, tuple[Path, ...]] = {
    "minixception": (MINIXCEPTION_WEIGHTS,),
    "minixception-ft": (MINIXCEPTION_FT,),
    "faceapi": (FACEAPI_MANIFEST, FACEAPI_MANIFEST.with_name("face_expression_model.bin")),
    "faceapi-ft": (FACEAPI_FT,),
    "facerec-ft": (FACEREC_FT,),
}
#: what ``site_model_name`` puts before the site's slug
SITE_PREFIX = "site-"


@dataclass(frozen=True)
class ModelInfo:
    name: str
    kind: str  # "bundled", "trained" or "adapted"
    parent: str | None
    site: str | None
    created_at: str | None
    score: dict[str, Any] | None
    size_bytes: int
    bundled: bool
    description: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "parent": self.parent,
            "site": self.site,
            "created_at": self.created_at,
            "score": self.score,
            "size_bytes": self.size_bytes,
            "bundled": self.bundled,
            "description": self.description,
        }


class FittedAdapter(Protocol):
    """What registering needs of an adaptation's result (app.training.adapt.AdaptResult)."""

    n_labels: int

    @property
    def W(self) -> npt.NDArray[np.float32]: ...  # noqa: N802

    @property
    def b(self) -> npt.NDArray[np.float32]: ...

    def figures(self) -> dict[str, object]: ...


def _bundled(name: str) -> ModelInfo:
    members = name.split("+")
    size = sum(f.stat().st_size for m in members for f in _BUNDLED_FILES[m] if f.is_file())
    return ModelInfo(name, "bundled", None, None, None, None, size, True, CHOICES.get(name, "bundled"))


def sidecar(registry: Path, name: str) -> dict[str, Any] | None:
    """A registered model's ``NAME.json`` (None when it has none or it is unreadable)."""
    path = registry / f"{name}.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _registered(registry: Path, name: str) -> ModelInfo:
    path = registry / f"{name}.pt"
    doc = sidecar(registry, name) or {}
    kind = str(doc.get("kind") or "trained")
    description = (
        f"adapted to site {doc.get('site')} from {doc.get('parent')}"
        if kind == "adapted"
        else "registered (groupmood train --register)"
    )
    return ModelInfo(
        name,
        kind,
        doc.get("parent"),
        doc.get("site"),
        doc.get("created_at"),
        doc.get("score"),
        path.stat().st_size,
        False,
        description,
    )


def _registered_names(registry: Path) -> list[str]:
    if not registry.is_dir():
        return []
    return [
        p.stem for p in sorted(registry.glob("*.pt")) if REGISTERED_NAME.fullmatch(p.stem) and p.stem not in BUNDLED
    ]


def list_models(registry: Path) -> list[ModelInfo]:
    """The bundled models (the default first), then the registered ones by name."""
    return [_bundled(name) for name in CHOICES] + [_registered(registry, n) for n in _registered_names(registry)]


def model_info(registry: Path, name: str) -> ModelInfo:
    if name in CHOICES or name in BUNDLED:
        return _bundled(name)
    if REGISTERED_NAME.fullmatch(name) and (registry / f"{name}.pt").is_file():
        return _registered(registry, name)
    known = ", ".join(m.name for m in list_models(registry))
    raise ModelError(f"no model named {name!r}; the models are: {known}")


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)


def _check_new_name(name: str) -> None:
    if not REGISTERED_NAME.fullmatch(name) or name in BUNDLED or name.endswith(".pt"):
        raise ModelError(
            f"{name!r} cannot name a registered model: use letters, digits, - _ . (at most 100, not a path, "
            f"not one of {', '.join(BUNDLED)})"
        )


def now_iso() -> str:
    return datetime.now(UTC).replace(microsecond=0).isoformat()


def register_adapter(
    registry: Path, name: str, result: FittedAdapter, parent: str, site: str, meta: dict[str, Any]
) -> ModelInfo:
    """Write ``NAME.pt`` (the adapter) and ``NAME.json``; each file atomically, so a reader sees the
    old version or the new one. A model of that name is replaced (a site's new version)."""
    from app.pipeline.classify.adapter import save_adapter

    _check_new_name(name)
    registry.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {
        "kind": "adapted",
        "parent": parent,
        "site": site,
        "created_at": now_iso(),
        "score": result.figures(),
        "labels": result.n_labels,
        "recordings": list(meta.get("recordings", [])),
        **{k: v for k, v in meta.items() if k != "recordings"},
    }
    _write_json(registry / f"{name}.json", doc)
    save_adapter(registry / f"{name}.pt", name=name, parent=parent, W=result.W, b=result.b, meta=doc)
    return _registered(registry, name)


def write_trained_sidecar(registry: Path, name: str, *, parent: str | None, meta: dict[str, Any]) -> None:
    """``NAME.json`` for a network registered by ``groupmood train --register``."""
    _check_new_name(name)
    doc = {"kind": "trained", "parent": parent, "site": None, "created_at": now_iso(), "score": None, **meta}
    _write_json(registry / f"{name}.json", doc)


def remove_model(registry: Path, name: str) -> None:
    """Delete a registered model (its file, its sidecar and its reliability fit, if any)."""
    if name in CHOICES or name in BUNDLED:
        raise ModelError(f"{name} is bundled with groupmood and cannot be removed")
    model_file(registry, name)
    for path in (registry / f"{name}.json", registry / f"reliability-{name}.json", registry / f"{name}.pt"):
        path.unlink(missing_ok=True)


def model_file(registry: Path, name: str) -> Path:
    """A registered model's file (to export it); bundled models ship with groupmood and have none here."""
    if name in CHOICES or name in BUNDLED:
        raise ModelError(f"{name} is bundled with groupmood: every installation has it, there is nothing to export")
    path = registry / f"{name}.pt"
    if not REGISTERED_NAME.fullmatch(name) or not path.is_file():
        known = ", ".join(_registered_names(registry)) or "none"
        raise ModelError(f"no registered model named {name!r}; the registered models are: {known}")
    return path


def site_model_name(site: str) -> str:
    """The name a site's adapted model is registered under: ``site-`` and a slug of the site's name
    (accents dropped, other characters as ``-``); a name with no letter or digit left gets a hash."""
    ascii_name = unicodedata.normalize("NFKD", site).encode("ascii", "ignore").decode()
    slug = re.sub(r"[^a-z0-9]+", "-", ascii_name.lower()).strip("-")
    if not slug:
        slug = hashlib.sha1(site.encode()).hexdigest()[:10]
    return (SITE_PREFIX + slug)[:100].rstrip("-")
