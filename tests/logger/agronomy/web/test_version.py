"""The web page names the tlog version that serves it, in its footer."""

from __future__ import annotations

import importlib.metadata
from typing import Any


def test_the_page_names_the_version_in_its_footer(client: Any) -> None:
    r = client.get("/")
    assert r.status_code == 200
    footer = r.text.split('<footer class="foot">', 1)[1].split("</footer>", 1)[0]
    assert f'<span id="version">{importlib.metadata.version("tlog")}</span>' in footer
    assert "{{TLOG_VERSION}}" not in r.text
