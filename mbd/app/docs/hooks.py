"""MkDocs hook (mkdocs.yml ``hooks:``): a page's ``<!-- mbd:NAME -->`` marker is replaced by what
mbd.app.docs.results renders for NAME from the project's results, reports and generated/ at build time,
so that no figure of the site is typed by hand. An unknown NAME fails the build."""
from __future__ import annotations

import re
from pathlib import Path

MARKER = re.compile(r"<!-- mbd:([a-z0-9-]+) -->")


def on_page_markdown(markdown: str, page, config, files) -> str:
    from mbd.app.docs.results import RENDERERS
    root = Path(config["config_file_path"]).resolve().parent

    def render(m: re.Match) -> str:
        name = m.group(1)
        if name not in RENDERERS:
            raise KeyError(f"{page.file.src_path}: unknown marker mbd:{name} (known: {', '.join(sorted(RENDERERS))})")
        if name == "make-help":             # links relative to the page that shows the table
            return RENDERERS[name](root, page.file.src_uri)
        return RENDERERS[name](root)
    return MARKER.sub(render, markdown)
