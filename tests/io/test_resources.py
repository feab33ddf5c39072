"""Name resolution of bundled data (STYLE rule 9): a path as given, else a bundled name, else an error
that lists the names; `locate` gives the same file with its modification time (the map caches' key)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from qsim.core.errors import QsimError
from qsim.io.resources import data_dir, locate, resolve


def test_a_bundled_name_resolves_to_the_bundled_file():
    p = resolve("MC_AC75_eff", "maps")
    assert p == data_dir("maps") / "MC_AC75_eff.csv" and p.is_file()
    path, mtime = locate("MC_AC75_eff", "maps")
    assert path == str(p) and mtime == os.stat(p).st_mtime


def test_a_file_beside_the_vehicle_comes_first_then_the_working_folder(tmp_path, monkeypatch):
    here, there = tmp_path / "here", tmp_path / "vehicle_dir"
    here.mkdir()
    there.mkdir()
    (here / "MC_AC75_eff").write_text("cwd\n")  # a file named like the bundled map, no extension
    monkeypatch.chdir(here)
    assert resolve("MC_AC75_eff", "maps") == Path("MC_AC75_eff")  # an existing path is used as given
    assert resolve("MC_AC75_eff", "maps", base_dir=there) == Path("MC_AC75_eff")
    (there / "MC_AC75_eff").write_text("beside\n")
    assert resolve("MC_AC75_eff", "maps", base_dir=there) == there / "MC_AC75_eff"
    path, _ = locate("MC_AC75_eff", "maps", base_dir=there)
    assert Path(path).read_text() == "beside\n"


def test_a_folder_is_not_a_file_and_no_extension_is_guessed_for_a_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "MC_AC75_eff").mkdir()  # a folder with the bundled name: skipped, the bundled map found
    assert resolve("MC_AC75_eff", "maps") == data_dir("maps") / "MC_AC75_eff.csv"
    with pytest.raises(QsimError, match="no such file or bundled map 'maps/MC_AC75_eff'"):
        resolve("maps/MC_AC75_eff", "maps")  # a path (it has a slash): used as given or not at all


def test_an_unknown_name_lists_the_bundled_ones_with_a_suggestion():
    with pytest.raises(QsimError) as info:
        locate("MC_AC75_ef", "maps")
    assert "MC_AC75_eff" in info.value.fix and "did you mean" in info.value.fix.lower()


def test_the_modification_time_follows_the_file(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("a\n")
    os.utime(f, (1_000_000_000, 1_000_000_000))
    assert locate(str(f), "maps") == (str(f), 1_000_000_000.0)
    os.utime(f, (1_000_000_500, 1_000_000_500))
    assert locate(str(f), "maps")[1] == 1_000_000_500.0  # (an edited map is read again)
