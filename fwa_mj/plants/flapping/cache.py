"""Where the wrench maps are cached on disk (:func:`cache_dir`): a trusted folder
(fwa_mj/cache_trust.py), since a map decides how a flapping flight is flown."""

from __future__ import annotations

import os
from pathlib import Path

from fwa_mj.cache_trust import trusted_folder

__all__ = ["cache_dir"]


def cache_dir(configured: str | None = None) -> Path:
    """Where maps are cached: the configured folder, else $FWA_MJ_CACHE, else
    ~/.cache/fwa-mj, each with a ``wrench_maps`` subfolder. Created private; a folder that
    someone else owns or may write is refused (:class:`fwa_mj.cache_trust.UntrustedCache`).
    A folder that cannot be created is returned as it is (nothing is read from it, and a map
    that cannot be saved costs a rebuild next time, never the run)."""
    if configured:
        folder = Path(configured)
    else:
        base = os.environ.get("FWA_MJ_CACHE")
        folder = (Path(base) if base else Path.home() / ".cache" / "fwa-mj") / "wrench_maps"
    try:
        return trusted_folder(folder, what="wrench-map cache folder",
                              setting="plant.mujoco.allocation.cache_dir or $FWA_MJ_CACHE")
    except PermissionError:
        return folder
