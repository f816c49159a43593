"""The row-start option (lgm_lite.commands.row_start): a row begun beside a lone block goes on its face
towards the workspace centre. Hand-made block states, then short SPOT-Q recordings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lgm_lite.commands import row_start
from lgm_lite.commands.labels import _states
from lgm_lite.commands.recording import RecordingError, record_pairs
from lgm_lite.world.geometry import Workspace
from lgm_lite.world.scene import BlockState

WS = Workspace()


def block(color: str, x: float, y: float, yaw: float = 0.0) -> BlockState:
    """An upright block on the table at (x, y) world metres, turned by ``yaw`` about the vertical."""
    return BlockState(color, (x, y, 0.025), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))


def test_a_block_is_lone_without_a_neighbour_in_view_within_8_cm_other_than_the_moved_one():
    cx, cy = WS.center_x, WS.center_y
    states = [block("red", cx, cy), block("blue", cx + 0.06, cy), block("green", cx - 0.12, cy)]
    assert not row_start.is_lone(states, 0, exclude=2, workspace=WS)  # blue is 6 cm away
    assert row_start.is_lone(states, 0, exclude=1, workspace=WS)  # blue is the block being moved; green is 12 cm
    off_view = [block("red", WS.x_max - 0.02, cy), block("blue", WS.x_max + 0.04, cy)]
    assert row_start.is_lone(off_view, 0, exclude=-1, workspace=WS)  # a neighbour out of view does not count


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.6])
def test_centre_face_looks_towards_the_centre_and_mirrors_with_the_scene(yaw):
    cx, cy = WS.center_x, WS.center_y
    left = block("red", cx - 0.12, cy + 0.03, yaw)
    face = row_start.centre_face(left, WS)
    towards = np.array([cx, cy]) - np.array(left.position[:2])
    assert face @ towards >= np.cos(np.pi / 4) * np.linalg.norm(towards) - 1e-9  # within 45 degrees
    mirrored = block("red", cx + 0.12, cy + 0.03, -yaw)  # the scene mirrored across the centre's x
    assert row_start.centre_face(mirrored, WS) == pytest.approx(face * np.array([-1.0, 1.0]))


def test_face_cells_are_the_wedge_beside_the_block_that_the_face_looks_out_on():
    cx, cy = WS.center_x, WS.center_y
    b = block("red", cx - 0.1, cy)
    cells = row_start.face_cells(b, np.array([1.0, 0.0]), side=56, stride=4, workspace=WS)
    assert cells.shape == (56, 56) and cells.any()

    def cell(x: float, y: float) -> tuple[int, int]:
        row, col = WS.world_to_pixel(x, y)
        return row // 4, col // 4

    assert cells[cell(cx - 0.1 + 0.06, cy)]  # one row slot towards +x
    for x, y in ((cx - 0.16, cy), (cx - 0.1, cy + 0.06), (cx - 0.1 + 0.15, cy)):  # behind, beside, too far
        assert not cells[cell(x, y)]


def test_row_start_is_checked_and_the_default_keeps_spotqs_own_places():
    with pytest.raises(RecordingError, match="unknown row start 'middle'; expected one of policy, centre"):
        record_pairs("rows", 1, seed=0, source="spotq", row_start="middle")
    with pytest.raises(RecordingError, match="--row-start centre applies to rows recorded from SPOT-Q"):
        record_pairs("stacks", 1, seed=0, source="spotq", row_start="centre")
    default, info = record_pairs("rows", 4, seed=0, source="spotq", progress=False)
    policy, _ = record_pairs("rows", 4, seed=0, source="spotq", progress=False, row_start="policy")
    assert info["row_start"] == "policy" and [p.place_pixel for p in default] == [p.place_pixel for p in policy]


def test_spotq_rows_begun_beside_a_lone_block_face_the_centre():
    pairs, info = record_pairs("rows", 12, seed=0, source="spotq", progress=False, row_start="centre")
    assert info["row_start"] == "centre"
    lone = 0
    for pair in pairs:
        states = _states(pair.poses, pair.colors)
        if not row_start.is_lone(states, pair.target, pair.grasped, WS):
            continue
        lone += 1
        b = np.array(states[pair.target].position[:2])
        place = np.array(WS.pixel_to_world(*pair.place_pixel))
        assert (place - b) @ (np.array([WS.center_x, WS.center_y]) - b) > 0, pair.command
    assert lone >= 2
