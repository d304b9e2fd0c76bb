"""Every picture of the package draws a kind in one colour (kinds.KIND_COLOURS)."""

import pytest

from crestrl.kinds import FOLLOWER, KIND_COLOURS, LEADER, PLACODE, kind_rgb


def test_kind_rgb_decodes_the_hex_palette() -> None:
    assert kind_rgb(LEADER) == (0xD6, 0x27, 0x28)
    assert kind_rgb(FOLLOWER) == (0x1F, 0x77, 0xB4)
    assert kind_rgb(PLACODE) == (0x2C, 0xA0, 0x2C)
    assert len(set(KIND_COLOURS.values())) == 3


def test_figures_renderer_and_videos_share_the_palette() -> None:
    pytest.importorskip("matplotlib")
    from crestrl.drawing import figures, render, video

    for kind in (LEADER, FOLLOWER, PLACODE):
        assert figures.COLOURS[kind] == KIND_COLOURS[kind]
        assert video._FILL[kind] == kind_rgb(kind)
    assert render.COLORS == {LEADER: KIND_COLOURS[LEADER], FOLLOWER: KIND_COLOURS[FOLLOWER]}
    assert render.PLACODE_COLOR == KIND_COLOURS[PLACODE]
