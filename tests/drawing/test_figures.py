"""The one PNG writer of the figures."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pytest

from crestrl.drawing import figures


def test_save_png_writes_a_png_closes_the_figure_and_leaves_no_temporary(tmp_path: Path) -> None:
    fig, axes = figures.new_figure(1)
    axes[0].plot([0, 1], [1, 0])
    path = figures.save_png(fig, tmp_path / "f.png")
    assert path == tmp_path / "f.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert fig.number not in plt.get_fignums()
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_save_png_keeps_the_old_file_when_saving_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "f.png"
    target.write_bytes(b"old")
    fig, _ = figures.new_figure(1)

    def half_written(tmp: Path, **_: object) -> None:
        Path(tmp).write_bytes(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(fig, "savefig", half_written)
    with pytest.raises(OSError, match="disk full"):
        figures.save_png(fig, target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    plt.close(fig)
