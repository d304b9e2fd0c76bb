"""Atomic writes: complete new content or untouched old content, and no stray temp files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crestrl.io import atomic_path, save_npz, write_csv, write_json, write_text


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


def test_atomic_path_temp_is_hidden_sibling(tmp_path: Path) -> None:
    final = tmp_path / "out.txt"
    with atomic_path(final) as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(".out.txt")
        assert tmp.name.endswith(".tmp")
        assert not final.exists()  # nothing visible until the block succeeds
        tmp.write_text("new")
    assert final.read_text() == "new"
    assert not tmp.exists()
    assert _leftovers(tmp_path) == []


def test_atomic_path_keeps_old_file_when_writer_raises(tmp_path: Path) -> None:
    final = tmp_path / "out.txt"
    final.write_text("old")
    with pytest.raises(RuntimeError, match="boom"), atomic_path(final) as tmp:
        tmp.write_text("half-writ")
        raise RuntimeError("boom")
    assert final.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_atomic_path_no_file_when_writer_raises_before_writing(tmp_path: Path) -> None:
    final = tmp_path / "out.txt"
    with pytest.raises(KeyError), atomic_path(final):
        raise KeyError("x")
    assert list(tmp_path.iterdir()) == []


def test_write_text_replaces(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    write_text(path, "one\n")
    write_text(str(path), "two\r\n")  # str paths accepted; newlines not translated
    assert path.read_bytes() == b"two\r\n"


def test_write_json_numpy_and_format(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    obj = {
        "z": np.int64(3),
        "a": np.float32(0.5),
        "flag": np.bool_(True),
        "arr": np.arange(3),
        "f": np.float64(0.1),
    }
    write_json(path, obj)
    text = path.read_text()
    assert text.endswith("}\n")
    assert '\n  "z": 3,' in text  # indent 2
    loaded = json.loads(text)
    assert list(loaded) == ["z", "a", "flag", "arr", "f"]  # insertion order, not sorted
    assert loaded == {"z": 3, "a": 0.5, "flag": True, "arr": [0, 1, 2], "f": 0.1}


@pytest.mark.parametrize("bad", [float("nan"), np.float32("inf"), np.array([1.0, np.nan])])
def test_write_json_refuses_nan_and_keeps_old(tmp_path: Path, bad: object) -> None:
    path = tmp_path / "m.json"
    write_json(path, {"ok": 1})
    with pytest.raises(ValueError):
        write_json(path, {"bad": bad})
    assert json.loads(path.read_text()) == {"ok": 1}
    assert _leftovers(tmp_path) == []


def test_write_json_unknown_type(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="object"):
        write_json(tmp_path / "m.json", {"x": object()})
    assert list(tmp_path.iterdir()) == []


def test_write_csv(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    write_csv(path, ["step", "reward", "note"], [(0, 0.1, None), [1, np.float64(2.5), "a,b"]])
    assert path.read_text() == 'step,reward,note\n0,0.1,\n1,2.5,"a,b"\n'


def test_write_csv_bad_row_keeps_old(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    write_csv(path, ["a"], [[1]])
    with pytest.raises(ValueError, match="row 1 has 2 fields"):
        write_csv(path, ["a"], [[2], [3, 4]])
    assert path.read_text() == "a\n1\n"
    assert _leftovers(tmp_path) == []


def test_save_npz_exact_name(tmp_path: Path) -> None:
    path = tmp_path / "fields.bin"  # no .npz suffix: must not become fields.bin.npz
    save_npz(path, path=np.arange(4), c=np.ones((2, 3), dtype=np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fields.bin"]
    with np.load(path) as data:
        np.testing.assert_array_equal(data["path"], np.arange(4))
        assert data["c"].dtype == np.float32
