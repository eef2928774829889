"""Where the wrench maps are cached on disk (:func:`cache_dir`)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir(configured: str | None = None) -> Path:
    """Where maps are cached: the configured folder, else $FWA_MJ_CACHE, else
    ~/.cache/fwa-mj, each with a ``wrench_maps`` subfolder."""
    if configured:
        return Path(configured)
    base = os.environ.get("FWA_MJ_CACHE")
    root = Path(base) if base else Path.home() / ".cache" / "fwa-mj"
    return root / "wrench_maps"
