"""What `fwa-mj run` does before its flight, done faster with the same result
(docs/performance.md, "Start-up imports (session 8)"): the manifest's versions read off the
metadata headers, its two git commands at once, the entry points read once a process."""

from __future__ import annotations

import importlib.metadata
import subprocess
from pathlib import Path
from typing import Any

import pytest

from fwa_mj import manifest, registry
from fwa_mj.paths import repo_root


def test_the_header_versions_are_the_stdlibs_for_every_installed_distribution() -> None:
    dists = list(importlib.metadata.distributions())
    assert len(dists) > 5
    read = 0
    for dist in dists:
        quick = manifest._header_version(dist)
        if quick is not None:
            read += 1
            assert quick == dist.version, dist.metadata["Name"]
    assert read >= len(dists) // 2  # the quick path is the one taken


class _Fake(importlib.metadata.Distribution):
    def __init__(self, text: str):
        self.text = text

    def read_text(self, filename: str) -> str | None:
        return self.text if filename == "METADATA" else None

    def locate_file(self, path: Any) -> Path:
        return Path(str(path))


@pytest.mark.parametrize("text", [
    "Metadata-Version: 2.1\nName: a\nVersion: 1.2.3\n\nVersion: 9\n",
    "Metadata-Version: 2.1\nname: a\nVERSION:\t1.0rc1  \nSummary: x\n",
    "Name: a\nVersion: 1.0\n  folded\n",          # folded: the stdlib reads it
    "Name: a\r\nVersion: 2.0\r\n\r\n",           # CR LF: the stdlib reads it
    "Name: a\nSummary: no version\n\nVersion: 3\n",  # none among the headers
    "Name: a\n  folded name\nVersion: 4\n",
])
def test_the_header_version_is_the_stdlibs_or_left_to_it(text: str) -> None:
    dist = _Fake(text)
    quick = manifest._header_version(dist)
    assert quick is None or quick == dist.version
    if "folded" in text or "\r" in text or "no version" in text:
        assert quick is None


def test_the_git_commit_is_what_the_two_commands_say() -> None:
    root = repo_root()
    if root is None:
        pytest.skip("not a checkout")

    def git(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                              timeout=30, check=False)

    head = git("rev-parse", "HEAD")
    if head.returncode != 0:
        assert manifest._git_commit() is None
        return
    dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    assert manifest._git_commit() == head.stdout.strip() + ("+dirty" if dirty else "")


def test_a_checkout_git_cannot_read_has_no_commit(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(manifest, "repo_root", lambda: tmp_path)  # not a repository
    assert manifest._git_commit() is None


def test_the_entry_points_are_read_once_for_every_slot(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[dict[str, Any]] = []
    real = importlib.metadata.entry_points

    def counted(**kwargs: Any) -> Any:
        calls.append(kwargs)
        return real(**kwargs)

    monkeypatch.setattr(registry, "_ENTRY_POINTS", None)
    monkeypatch.setattr(importlib.metadata, "entry_points", counted)
    for group in ("fwa_mj.plants", "fwa_mj.controllers", "fwa_mj.estimators"):
        assert list(registry._entry_points(group)) == list(real(group=group))
    assert calls == [{}]
