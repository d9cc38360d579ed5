# SPDX-License-Identifier: BSD-3-Clause
"""Offline docs, the landing page, plots, unit systems and windowed, decimated histories."""

from __future__ import annotations

import io
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from service.views.decimate import minmax_indices, window
from service.views.units import STANDARD_GRAVITY, channel_unit, metric_unit

from ..conftest import wait_done

ASSET = re.compile(r"""(?:src|href)\s*=\s*["']([^"']+)["']""")


def local_only(html: str) -> list[str]:
    """Every src/href of a page; each must be a path on this server."""
    urls = ASSET.findall(html)
    off = [u for u in urls if re.match(r"^(https?:)?//", u)]
    assert not off, off
    return urls


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_docs_pages_load_every_asset_from_the_service(client, path):
    resp = client.get(path)
    assert resp.status_code == 200 and resp.headers["content-type"].startswith("text/html")
    urls = local_only(resp.text)
    assert any(u.endswith(".js") for u in urls)
    for u in urls:
        asset = client.get(u)
        assert asset.status_code == 200 and len(asset.content) > 1000, u
    assert "fonts.googleapis" not in resp.text and "cdn.jsdelivr" not in resp.text


def test_landing_page_links_docs_presets_and_recent_runs(client):
    sim = client.post("/v1/simulations", params={"wait": "true"}, json={"name": "landing run"}).json()
    resp = client.get("/")
    assert resp.status_code == 200
    local_only(resp.text)
    for needle in ('href="/docs"', 'href="/redoc"', "paper-2026", "barrier-four-mass", f"/simulations/{sim['id']}"):
        assert needle in resp.text
