"""/api/v1/models: the emotion models a request may name (bundled, then registered), each with its
kind, parent, site and score; export a registered one's file; remove one no site uses.

Models are named, never given by path (``app/pipeline/model_store.py`` keeps the registry folder).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Response, status
from fastapi import Path as PathParam
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field

from app.api.deps import SessionDep, SettingsDep
from app.api.routing import ThreadedRoute
from app.api.schemas import error_responses
from app.db import adaptations as store

router = APIRouter(prefix="/models", tags=["models"], responses=error_responses(422), route_class=ThreadedRoute)

ModelName = Annotated[
    str,
    PathParam(
        min_length=1,
        max_length=200,
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$",
        description="a model's name, as GET /models lists it",
    ),
]
ONE = error_responses(404, 422, reasons={404: "no such model (the answer lists the known ones)"})


class ModelPublic(BaseModel):
    name: str
    kind: str = Field(description="bundled, trained (groupmood train --register) or adapted (a site's adapter)")
    parent: str | None = Field(description="the model an adapted one reads faces with")
    site: str | None = Field(description="the site an adapted model was fitted to")
    created_at: str | None
    score: dict[str, Any] | None = Field(description="an adapted model's cross-validated scores and gain")
    size_bytes: int
    bundled: bool = Field(description="shipped with groupmood: cannot be removed or exported")
    description: str
    used_by: list[str] = Field(description="the sites whose default model it is")


class ModelsPublic(BaseModel):
    data: list[ModelPublic]
    count: int


def _public(session: Any, info: Any) -> ModelPublic:
    used_by = [s.name for s in store.sites_using_model(session, model=info.name)]
    fields = ("name", "kind", "parent", "site", "created_at", "score", "size_bytes", "bundled", "description")
    return ModelPublic(**{k: getattr(info, k) for k in fields}, used_by=used_by)


def _info(settings: Any, name: str) -> Any:
    from app.pipeline import model_store
    from app.pipeline.models import ModelError

    try:
        return model_store.model_info(settings.registry, name)
    except ModelError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None


@router.get("", response_model=ModelsPublic, summary="The emotion models: bundled first, then registered")
def list_models(session: SessionDep, settings: SettingsDep) -> Any:
    from app.pipeline import model_store

    data = [_public(session, m) for m in model_store.list_models(settings.registry)]
    return ModelsPublic(data=data, count=len(data))


@router.get("/{name}", response_model=ModelPublic, summary="One model: kind, parent, site, score", responses=ONE)
def get_model(name: ModelName, session: SessionDep, settings: SettingsDep) -> Any:
    return _public(session, _info(settings, name))


@router.get(
    "/{name}/file",
    response_class=FileResponse,
    summary="Export a registered model's file (copy it to another installation's models folder, or "
    "groupmood train --register it there)",
    responses={
        200: {"content": {"application/octet-stream": {}}},
        **error_responses(404, 409, 422, reasons={404: "no such model", 409: "a bundled model has no file to export"}),
    },
)
def export_model(name: ModelName, settings: SettingsDep) -> Response:
    from app.pipeline import model_store

    info = _info(settings, name)
    if info.bundled:
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"{name} is bundled with groupmood: every installation has it, nothing to export"
        )
    path = model_store.model_file(settings.registry, name)
    headers = {"Content-Disposition": f'attachment; filename="{name}.pt"'}
    return FileResponse(path, media_type="application/octet-stream", headers=headers)


@router.delete(
    "/{name}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Remove a registered model (not a bundled one, nor one a site uses as its default)",
    responses=error_responses(404, 409, 422, reasons={404: "no such model", 409: "bundled, or a site's default model"}),
)
def remove_model(name: ModelName, session: SessionDep, settings: SettingsDep) -> Response:
    from app.pipeline import model_store
    from app.pipeline.models import ModelError

    info = _info(settings, name)
    if info.bundled:
        raise HTTPException(status.HTTP_409_CONFLICT, f"{name} is bundled with groupmood and cannot be removed")
    sites = [s.name for s in store.sites_using_model(session, model=name)]
    if sites:
        listed = ", ".join(repr(s) for s in sites)
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"{name} is the default model of site {listed}: give the site another first "
            "(PUT /api/v1/sites/{site}/model)",
        )
    try:
        model_store.remove_model(settings.registry, name)
    except ModelError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from None
    return Response(status_code=status.HTTP_204_NO_CONTENT)
