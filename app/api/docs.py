"""/docs (Swagger UI) and /redoc (ReDoc) from files the package ships under static/vendor/: no CDN,
no web fonts, no inline script (the page's settings are data attributes read by static/js/api-docs.js)."""

from __future__ import annotations

from html import escape

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

from app.api.routing import ThreadedRoute

router = APIRouter(include_in_schema=False, route_class=ThreadedRoute)

PAGE = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <meta name="viewport" content="width=device-width, initial-scale=1">
  <title>{title}</title>
  <link rel="icon" href="data:,">
  {head}
</head>
<body>
  {body}
</body>
</html>
"""


def _page(title: str, head: str, body: str) -> HTMLResponse:
    return HTMLResponse(PAGE.format(title=escape(title), head=head, body=body))


@router.get("/docs", response_class=HTMLResponse)
def swagger_ui() -> HTMLResponse:
    return _page(
        "groupmood API · try it",
        '<link rel="stylesheet" href="/static/vendor/swagger-ui/swagger-ui.css">',
        '<div id="swagger-ui" data-openapi="/openapi.json"></div>\n'
        '  <script src="/static/vendor/swagger-ui/swagger-ui-bundle.js"></script>\n'
        '  <script src="/static/js/api-docs.js"></script>',
    )


@router.get("/redoc", response_class=HTMLResponse)
def redoc() -> HTMLResponse:
    return _page(
        "groupmood API · reference",
        "",
        '<div id="redoc" data-openapi="/openapi.json"></div>\n'
        '  <script src="/static/vendor/redoc/redoc.standalone.js"></script>\n'
        '  <script src="/static/js/api-docs.js"></script>',
    )
