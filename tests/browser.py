"""Headless Chromium for the tests that look at pages (the replay, the documentation site):
Debian's package, driven by playwright, with a fresh profile and no network of its own."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

CHROMIUM = shutil.which("chromium")
REASON = "Debian's chromium is not installed (.ci/run installs it)"


def launch(p: Any, profile: Path, width: int, height: int) -> Any:
    """A persistent context on a fresh ``profile`` folder (``p``: playwright's handle)."""
    return p.chromium.launch_persistent_context(
        str(profile),
        executable_path=CHROMIUM,
        headless=True,
        viewport={"width": width, "height": height},
        args=["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"],
    )
