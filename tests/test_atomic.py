"""navol.atomic: the one atomic directory swap (fsync, then rename) used by both checkpoint writers."""

from __future__ import annotations

import os
import re

import pytest

from navol.atomic import replace_dir, temp_sibling


def _fill(d, text):
    d.mkdir()
    (d / "sub").mkdir()
    (d / "a.txt").write_text(text)
    (d / "sub" / "b.txt").write_text(text * 2)


def test_replace_dir_swaps_in_a_new_directory_and_flushes_every_file(tmp_path, monkeypatch):
    target = tmp_path / "ckpt"
    _fill(target, "old")
    tmp = temp_sibling(target)
    _fill(tmp, "new")
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    assert replace_dir(tmp, target) == target
    assert (target / "a.txt").read_text() == "new" and (target / "sub" / "b.txt").read_text() == "newnew"
    assert len(synced) >= 3  # both files and the parent directory
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt"]  # no tmp / old left behind


def test_replace_dir_creates_a_missing_target(tmp_path):
    tmp = temp_sibling(tmp_path / "new")
    _fill(tmp, "x")
    replace_dir(tmp, tmp_path / "new")
    assert (tmp_path / "new" / "a.txt").read_text() == "x" and not tmp.exists()


def test_temp_sibling_is_hidden_unique_and_names_the_writer(tmp_path):
    a, b = temp_sibling(tmp_path / "iter-000003"), temp_sibling(tmp_path / "iter-000003", "old")
    assert a != b and a.parent == tmp_path
    assert re.match(rf"^\.iter-000003\.tmp-{os.getpid()}-[0-9a-f]{{8}}$", a.name)
    assert re.match(rf"^\.iter-000003\.old-{os.getpid()}-[0-9a-f]{{8}}$", b.name)


def test_replace_dir_of_a_missing_source_raises_and_keeps_the_target(tmp_path):
    target = tmp_path / "ckpt"
    _fill(target, "old")
    with pytest.raises(FileNotFoundError):
        replace_dir(tmp_path / ".missing", target)
    assert (target / "a.txt").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["ckpt"]
