"""MkDocs hook: the reference pages generated from the code at every build (scripts/gen_reference.py).

They are added to the site in memory, so the docs folder holds no generated copy to go stale.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT))

import gen_reference  # noqa: E402


def on_files(files: Files, config: object) -> Files:
    for path, text in gen_reference.generate().items():
        existing = files.get_file_from_path(path)
        if existing is not None:
            files.remove(existing)
        files.append(File.generated(config, path, content=text))  # type: ignore[arg-type]
    return files


#: what a page must not load from elsewhere: the site is read offline (no fonts, scripts or styles)
EXTERNAL = re.compile(r"""<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)=["'](?:https?:)?//""", re.I)


def on_post_page(output: str, page: object, config: object) -> str:
    match = EXTERNAL.search(output)
    if match:
        raise PluginError(f"{page}: loads something from the network ({match.group(0)}...); the docs must work offline")
    return output
