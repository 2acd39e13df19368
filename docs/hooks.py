"""MkDocs hook: the reference pages generated from the code at every build (scripts/gen_reference.py).

They are added to the site in memory, so the docs folder holds no generated copy to go stale.
"""

from __future__ import annotations

import hashlib
import re
import sys
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))

import gen_reference  # noqa: E402


def on_files(files: Files, config: Any) -> Files:
    for path, text in gen_reference.generate().items():
        existing = files.get_file_from_path(path)
        if existing is not None:
            files.remove(existing)
        files.append(File.generated(config, path, content=text))
    return files


#: what a page must not load from elsewhere: the site is read offline (no fonts, scripts or styles)
EXTERNAL = re.compile(r"""<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)=["'](?:https?:)?//""", re.I)


#: an inline script (not a JSON data block): the dashboard's Content-Security-Policy (script-src 'self'),
#: which /docs-site/ is served under too, would block it
INLINE_SCRIPT = re.compile(r"<script>(.*?)</script>", re.S)


def on_post_page(output: str, page: Any, config: Any) -> str:
    match = EXTERNAL.search(output)
    if match:
        raise PluginError(f"{page}: loads something from the network ({match.group(0)}...); the docs must work offline")
    up = "../" * page.file.dest_uri.count("/")  # use_directory_urls is off: a page's folder depth

    def external(script: re.Match[str]) -> str:
        """The script's text moved into a file of the site, named by its content."""
        body = script.group(1)
        name = f"assets/javascripts/inline-{hashlib.sha256(body.encode()).hexdigest()[:16]}.js"
        target = Path(config["site_dir"]) / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(body)
        return f'<script src="{up}{name}"></script>'

    return INLINE_SCRIPT.sub(external, output)
