"""The built docs site under /docs-site/ (a fixed folder, when it was built), its link in the header,
and the dashboard's tooltips (app/web/glossary.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

import app.main
from app.web.glossary import TERMS
from tests.service.conftest import make_client


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "site"
    (folder / "guides").mkdir(parents=True)
    (folder / "index.html").write_text("<h1>groupmood docs</h1>")
    (folder / "guides" / "cli.html").write_text("<h1>The command line</h1>")
    (tmp_path / "secret.txt").write_text("not for the web")
    monkeypatch.setattr(app.main, "docs_site_dir", lambda: folder)
    return folder


def test_the_built_docs_are_served_and_linked(site: Path, tmp_path: Path) -> None:
    with make_client(tmp_path / "data") as client:
        assert "groupmood docs" in client.get("/docs-site/").text
        assert "The command line" in client.get("/docs-site/guides/cli.html").text
        assert 'href="/docs-site/index.html">Docs</a>' in client.get("/").text
        for escape in ("/docs-site/../secret.txt", "/docs-site/%2e%2e/secret.txt", "/docs-site/..%2fsecret.txt"):
            response = client.get(escape)
            assert "not for the web" not in response.text, escape


def test_without_built_docs_there_is_no_link(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(app.main, "docs_site_dir", lambda: None)
    with make_client(tmp_path / "data") as client:
        assert client.get("/docs-site/index.html").status_code == 404
        assert "/docs-site/" not in client.get("/").text


def test_the_docs_need_the_token_in_token_mode(site: Path, tmp_path: Path) -> None:
    token = "docs-token-" + "x" * 24
    with make_client(tmp_path / "data", api_token=token) as client:
        assert client.get("/docs-site/index.html", follow_redirects=False).status_code in (302, 303, 307, 401)
        ok = client.get("/docs-site/index.html", headers={"Authorization": f"Bearer {token}"})
        assert ok.status_code == 200 and "groupmood docs" in ok.text


def test_the_pages_explain_their_words(tmp_path: Path) -> None:
    with make_client(tmp_path / "data") as client:
        recordings = client.get("/").text
        live = client.get("/live").text
    for name, page in (
        ("beta", recordings),
        ("scene", recordings),
        ("fusion", recordings),
        ("smoothing", recordings),
        ("valence", live),
        ("scene", live),
    ):
        title = TERMS[name].split(":")[0]
        assert f'<abbr class="term" title="{title}:' in page, (name, title)
