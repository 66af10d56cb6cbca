"""One function resolves the paths of shipped model assets (``src/uamkit/assets``)."""

from __future__ import annotations

from pathlib import Path

from uamkit.errors import ModelError

ASSET_ROOT = Path(__file__).resolve().parent / "assets"


def asset_path(model: str, *parts: str) -> Path:
    """Path of a file inside the asset folder of ``model``; refuses unknown models."""
    folder = ASSET_ROOT / model
    if not folder.is_dir():
        known = sorted(p.name for p in ASSET_ROOT.iterdir() if p.is_dir())
        raise ModelError(f"unknown asset model '{model}'; shipped models are: {', '.join(known)}")
    return folder.joinpath(*parts)
