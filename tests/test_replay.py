"""The self-contained 3D replay page loads in headless Chromium and draws the scene."""

from __future__ import annotations

import numpy as np
import pytest

from browser import CHROMIUM, REASON, launch
from test_control import _fly, _plan
from uamkit.viz.replay import write_replay


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    result = _fly(_plan(0, 0.4), hold_s=0.5)
    path = tmp_path_factory.mktemp("replay") / "replay.html"
    write_replay(result, result.log.reference[:, :3], path)
    return path


def test_replay_is_one_offline_page(replay):
    """One HTML file, with its scene data inside (no server needed)."""
    text = replay.read_text()
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:500].lower()
    assert len(text) > 50_000


@pytest.mark.skipif(CHROMIUM is None, reason=REASON)
def test_replay_draws_in_headless_chromium(replay, tmp_path):
    """The page loads from disk, its 3D canvas draws more than the background, no errors logged
    (on a loaded machine the software renderer may take a while: the view is looked at again
    until it has drawn, for up to half a minute)."""
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    shot = tmp_path / "replay.png"
    drawn = 0.0
    with sync_playwright() as p:
        browser = launch(p, tmp_path / "profile", 960, 640)
        try:
            page = browser.new_page()
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(replay.as_uri())
            page.wait_for_selector("canvas", timeout=20_000)
            assert page.evaluate("document.querySelectorAll('canvas').length") >= 1
            for _ in range(20):
                page.wait_for_timeout(1500)
                page.screenshot(path=str(shot))
                drawn = _drawn_share(shot)
                if drawn > 0.01:
                    break
        finally:
            browser.close()
    assert not errors, errors
    assert drawn > 0.01, f"only {drawn:.2%} of the canvas differs from its background"


def _drawn_share(shot) -> float:
    """The share of the 3D view (away from the play bar and notices) that differs from its
    background colour."""
    from PIL import Image

    with Image.open(shot) as im:
        img = np.asarray(im.convert("RGB"), dtype=float)
    middle = img[100:560, 100:860]
    background = np.median(middle.reshape(-1, 3), axis=0)
    return float(np.mean(np.abs(middle - background).sum(axis=2) > 30))
