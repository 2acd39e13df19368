"""The README's commands run as written: its ``groupmood analyze`` examples on the demo clips (and the
printed summary it shows is the one the command prints), every other ``groupmood`` line parses, and its
Python example compiles against the client it imports."""

from __future__ import annotations

import ast
import re
import shlex
from pathlib import Path

import pytest

from app.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
DEMO = "app/assets/demo/"

#: ```lang ... ``` blocks in order: (lang, text)
BLOCKS = [(m.group(1), m.group(2)) for m in re.finditer(r"^```(\w*)\n(.*?)^```", README, re.M | re.S)]


def commands() -> list[str]:
    """Every ``groupmood ...`` line of the README's bash blocks, without its trailing comment."""
    found = []
    for lang, text in BLOCKS:
        if lang != "bash":
            continue
        for line in text.splitlines():
            for part in line.split("&&"):
                part = part.split(" # ")[0].strip()
                if part.startswith("groupmood "):
                    found.append(part)
    return found


DEMO_ANALYSES = [c for c in commands() if c.startswith(f"groupmood analyze {DEMO}")]


def shown_output(command: str) -> list[str] | None:
    """The ``text`` block right after the bash block that holds only ``command``: what the README says it prints."""
    for (lang, text), (next_lang, next_text) in zip(BLOCKS, BLOCKS[1:], strict=False):
        if lang == "bash" and text.strip() == command and next_lang == "text":
            return next_text.splitlines()
    return None


def test_readme_is_short_and_has_examples_to_run() -> None:
    assert len(README.splitlines()) <= 200
    assert len(DEMO_ANALYSES) >= 3, DEMO_ANALYSES
    assert any(shown_output(c) for c in DEMO_ANALYSES), "no example shows what it prints"


@pytest.mark.slow
@pytest.mark.parametrize("command", DEMO_ANALYSES)
def test_readme_analyze_example_runs_as_written(command: str, tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    args = shlex.split(command)[1:]
    args = [str(ROOT / a) if a.startswith(DEMO) else a for a in args]  # the README runs from the project folder
    monkeypatch.chdir(tmp_path)  # its output files land here
    assert main(args) == 0
    printed = capsys.readouterr().out.splitlines()
    options = dict(zip(args, args[1:], strict=False))
    for flag in ("--json", "--csv"):
        if flag in options:
            assert (tmp_path / options[flag]).stat().st_size > 0, f"{command}: {flag} wrote nothing"
    if "--keyframes" in options:
        assert list((tmp_path / options["--keyframes"]).glob("*.jpg")), f"{command}: no key frame written"
    shown = shown_output(command)
    if shown is not None:  # the README's copy of the summary: all but the timing of its first line
        assert printed[0].split(" - analysed")[0] == shown[0].split(" - analysed")[0]
        assert printed[1 : len(shown)] == shown[1:], f"the README shows another output for {command}"


@pytest.mark.parametrize("command", [c for c in commands() if c not in DEMO_ANALYSES])
def test_readme_command_parses(command: str) -> None:
    args = shlex.split(command)[1:]
    parsed = build_parser().parse_args(args)  # argparse exits (SystemExit) on an unknown option or command
    assert callable(parsed.run)


def test_readme_python_example_compiles_and_imports() -> None:
    sources = [text for lang, text in BLOCKS if lang == "python"]
    assert sources
    for source in sources:
        tree = ast.parse(source)
        compile(tree, "README.md", "exec")
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                module = __import__(node.module, fromlist=[a.name for a in node.names])
                for alias in node.names:
                    assert hasattr(module, alias.name), f"README imports {alias.name} from {node.module}"
