"""autopilot.output_dir: the one check of an output directory named by an option or a setting."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from autopilot.output_dir import prepare_output_dir


class Refused(Exception):
    pass


def test_a_missing_directory_is_created_with_its_parents_and_reported_as_created(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b"
    assert prepare_output_dir(out, "--out a/b", "the report goes there", Refused) is True
    assert out.is_dir()
    assert prepare_output_dir(out, "--out a/b", "the report goes there", Refused) is False   # it exists now


def test_a_file_in_its_place_is_one_sentence_naming_the_option_and_the_purpose(tmp_path: Path) -> None:
    (tmp_path / "plain").write_text("x")
    with pytest.raises(Refused) as info:
        prepare_output_dir(tmp_path / "plain", "--out plain", "the report goes there", Refused)
    assert str(info.value) == "--out plain: exists and is not a directory (the report goes there)"
    with pytest.raises(Refused) as info:
        prepare_output_dir(tmp_path / "plain" / "sub", "--out plain/sub", "the report goes there", Refused)
    assert str(info.value) == "--out plain/sub: cannot create the directory (Not a directory)"


def test_a_directory_this_user_cannot_write_into_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Permission bits do not stop root (who runs CI here), so the access check itself answers 'no'."""
    ro = tmp_path / "ro"
    ro.mkdir()
    asked: list[int] = []

    def no_write(path: object, mode: int) -> bool:
        asked.append(mode)
        return False

    monkeypatch.setattr(os, "access", no_write)
    with pytest.raises(Refused) as info:
        prepare_output_dir(ro, "log directory ro", "the logs go there", Refused)
    assert str(info.value) == "log directory ro: the directory is not writable by this user (the logs go there)"
    assert asked == [os.W_OK | os.X_OK]
