"""The docs site's reference is generated from the code (scripts/gen_reference.py, run by docs/hooks.py at
every ``mkdocs build``): every CLI option, every setting and every route appears in it, with a description;
the glossary has every term the dashboard's tooltips define; the site's navigation names pages that exist."""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

import pytest

from app.cli import build_parser
from app.pipeline.config import PipelineConfig
from app.settings import Settings
from app.web.glossary import TERMS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(ROOT / "scripts"))

import gen_reference  # noqa: E402


@pytest.fixture(scope="module")
def pages() -> dict[str, str]:
    return gen_reference.generate()


def test_every_cli_command_and_option_is_in_the_reference(pages: dict[str, str]) -> None:
    cli = pages["reference/cli.md"]
    for name, parser in gen_reference.walk_parsers(build_parser()):
        assert f"## `{name}`" in cli, name
        section = cli.split(f"## `{name}`", 1)[1].split("\n## ", 1)[0]
        for action in parser._actions:
            if action.help == argparse.SUPPRESS:
                continue
            for option in action.option_strings:  # --json, -h, ...
                assert re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", section), f"{name} {option}"
            if not action.option_strings and not isinstance(action, argparse._SubParsersAction):
                assert (action.metavar or action.dest) in section, f"{name} {action.dest}"


def test_every_setting_and_environment_variable_is_in_the_reference(pages: dict[str, str]) -> None:
    reference = pages["reference/settings.md"]
    rows = {line.split("|")[1].strip(): line for line in reference.splitlines() if line.startswith("| `")}
    for name in Settings.model_fields:
        row = rows.get(f"`GROUPMOOD_{name.upper()}`")
        assert row is not None, f"GROUPMOOD_{name.upper()} is not in the settings reference"
        assert row.rstrip(" |").split("|")[-1].strip(), (
            f"GROUPMOOD_{name.upper()} has no `#:` comment in app/settings.py"
        )
    for field in dataclasses.fields(PipelineConfig):
        row = rows.get(f"`{field.name}`")
        assert row is not None, f"{field.name} is not in the settings reference"
        assert row.rstrip(" |").split("|")[-1].strip(), f"{field.name} has no `#:` comment in app/pipeline/config.py"
    for variable in ("GROUPMOOD_MODELS_DIR", "GROUPMOOD_SHARED", "GROUPMOOD_TEST_DATABASE_URL"):
        assert variable in reference


def test_every_route_and_websocket_is_in_the_reference(pages: dict[str, str]) -> None:
    api = pages["reference/api.md"]
    document = gen_reference.openapi_document()
    for path, operations in document["paths"].items():
        for method in operations:
            assert f"## `{method.upper()} {path}`" in api, f"{method.upper()} {path}"
    for path in ("/api/v1/stream", "/api/v1/recordings/{recording_id}/live"):
        assert f"### `WS {path}`" in api
    for name in document["components"]["schemas"]:
        assert f"### {name}\n" in api


def test_the_glossary_defines_every_tooltip_term() -> None:
    glossary = (DOCS / "glossary.md").read_text().lower()
    for term in TERMS:
        word = "β (beta)" if term == "beta" else term
        assert f"**{word}**" in glossary, f"docs/glossary.md has no entry for {word!r} (app/web/glossary.py has)"


def test_the_navigation_names_pages_that_exist(pages: dict[str, str]) -> None:
    config = (ROOT / "mkdocs.yml").read_text()
    named = re.findall(r":\s+([\w/.-]+\.md)\s*$", config, re.M)
    assert len(named) > 20
    for page in named:
        assert (DOCS / page).is_file() or page in pages, (
            f"mkdocs.yml names {page}, which is neither in docs/ nor generated"
        )
    assert "font: false" in config  # Material's default fetches Google Fonts: the site must work offline
