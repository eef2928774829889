"""check_output_dir when another command creates the folder between its check and its mkdir
(two `fwa-mj run` started together: the second used to fail with "File exists")."""

from __future__ import annotations

from pathlib import Path

import pytest

from fwa_mj.outputs import OutputError, check_output_dir


def test_a_folder_created_by_another_command_meanwhile_is_used(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    runs = tmp_path / "runs"
    runs.mkdir()  # the other command won the race after this one's exists() check
    real_exists = Path.exists
    monkeypatch.setattr(Path, "exists",
                        lambda self: False if self == runs else real_exists(self))
    assert check_output_dir(runs, create=True) == runs


def test_a_file_in_the_folders_place_is_still_refused(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    runs.write_text("not a folder")
    with pytest.raises(OutputError, match="runs"):
        check_output_dir(runs, create=True)
