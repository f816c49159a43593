"""The simulated block world: heightmaps, scenes, determinism, bad input and the two action primitives."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pybullet as p
import pytest

from lgm_lite.world import BLOCK_SIZE, COLOR_NAMES, COLORS, IMAGE_SIZE, BlockWorld, WorldError, tasks
from lgm_lite.world.oracle import Oracle, grasp_angle
from lgm_lite.world.scene import OFF_TABLE_Z, TABLE_X, TABLE_Y, cube_tilt

HALF = BLOCK_SIZE / 2
SIDE_PX = 25  # a 5 cm cube is 25 pixels of 2 mm
UPRIGHT = (0.0, 0.0, 0.0, 1.0)
HEIGHT_TOL = 0.002


# -- fixtures and helpers ------------------------------------------------------------------


@pytest.fixture(scope="module")
def shared_world():
    world = BlockWorld(seed=0, num_blocks=4)
    yield world
    world.close()


@pytest.fixture
def world(shared_world):
    """The module's world, rebuilt from seed 0 with four blocks for every test."""
    shared_world.reset(0, num_blocks=4)
    return shared_world


def set_pose(world: BlockWorld, index: int, position, orientation=UPRIGHT) -> None:
    body = world.blocks[index].body_id
    p.resetBasePositionAndOrientation(body, list(position), list(orientation), physicsClientId=world.client)
    p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=world.client)


def park_other_blocks(world: BlockWorld, keep: set[int]) -> None:
    """Move every block not in ``keep`` to a far corner of the table, out of the camera's view."""
    for k, _ in enumerate(world.blocks):
        if k not in keep:
            set_pose(world, k, (0.76, -0.30 + 0.07 * k, HALF))


def square(center: tuple[int, int], half: int) -> np.ndarray:
    mask = np.zeros((IMAGE_SIZE, IMAGE_SIZE), dtype=bool)
    r, c = center
    mask[max(r - half, 0) : r + half + 1, max(c - half, 0) : c + half + 1] = True
    return mask


def bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.nonzero(mask)
    assert rows.size, "mask is empty"
    return int(rows.min()), int(rows.max()), int(cols.min()), int(cols.max())


def oracle_grasp(world: BlockWorld, color: str):
    """Grasp the ``color`` block the way the oracle does."""
    states = world.block_states()
    angle = grasp_angle(states, world.block(color).index)
    return world.grasp(world.block_pixel(color), angle)


def snapshot(world: BlockWorld):
    held = world.held
    spec = world.spec
    return (
        world.block_states(),
        held,
        (spec.seed, list(spec.colors), list(spec.positions), list(spec.yaws)),
        world.colors,
        world.sim_steps,
    )


def free_pixel(world: BlockWorld, clearance: float = 0.09) -> tuple[int, int]:
    """A pixel at least ``clearance`` from every block centre, preferring the image's middle."""
    ws = world.workspace
    states = world.block_states()
    best, best_key = None, None
    for row in range(40, IMAGE_SIZE - 40, 6):
        for col in range(40, IMAGE_SIZE - 40, 6):
            x, y = ws.pixel_to_world(row, col)
            gap = min(math.hypot(x - s.position[0], y - s.position[1]) for s in states)
            key = (gap >= clearance, -math.hypot(x - ws.center_x, y - ws.center_y))
            if best_key is None or key > best_key:
                best, best_key = (row, col), key
    assert best_key[0], "no free pixel in this scene"
    return best


def connected_clients() -> list[int]:
    return [i for i in range(256) if p.isConnected(i)]


def folded_difference(a: float, b: float) -> float:
    """Smallest difference between two cube yaws (a quarter turn maps a cube onto itself)."""
    d = (a - b) % (math.pi / 2)
    return min(d, math.pi / 2 - d)


# -- heightmap geometry --------------------------------------------------------------------


def test_observation_shapes_and_types(world):
    obs = world.observe()
    assert obs.color.shape == (IMAGE_SIZE, IMAGE_SIZE, 3) and obs.color.dtype == np.uint8
    assert obs.depth.shape == (IMAGE_SIZE, IMAGE_SIZE) and obs.depth.dtype == np.float32
    assert obs.ids.shape == (IMAGE_SIZE, IMAGE_SIZE) and obs.ids.dtype == np.int16
    assert set(np.unique(obs.ids)) == {-1, 0, 1, 2, 3}


@pytest.mark.parametrize("pixel", [(112, 112), (100, 120), (20, 20), (200, 30), (30, 203), (190, 180)])
def test_block_at_a_pixel_centre_is_a_25_pixel_square_5cm_high(world, pixel):
    park_other_blocks(world, keep={0})
    x, y = world.workspace.pixel_to_world(*pixel)
    set_pose(world, 0, (x, y, HALF))
    obs = world.observe()
    mask = obs.ids == 0
    half = SIDE_PX // 2
    assert mask[square(pixel, half - 1)].all(), "the block's square has holes or is misplaced"
    assert not mask[~square(pixel, half + 1)].any(), f"block pixels outside the expected square: {bbox(mask)}"
    r0, r1, c0, c1 = bbox(mask)
    assert SIDE_PX - 1 <= r1 - r0 + 1 <= SIDE_PX + 1 and SIDE_PX - 1 <= c1 - c0 + 1 <= SIDE_PX + 1
    assert mask.sum() == (r1 - r0 + 1) * (c1 - c0 + 1), "an unrotated cube must be a filled rectangle"
    assert obs.depth[mask] == pytest.approx(BLOCK_SIZE, abs=HEIGHT_TOL)
    assert np.abs(obs.depth[~mask]).max() < HEIGHT_TOL, "table pixels must be at height 0"
    assert (obs.ids[~mask] == -1).all()


@pytest.mark.parametrize(("d_col", "d_row"), [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)])
def test_heightmap_samples_the_world_at_pixel_centres(world, d_col, d_row):
    """A block whose edges lie a quarter pixel from pixel centres covers exactly the pixels whose centres it covers.

    ``pixel_to_world`` says a pixel stands for the point at its centre, and ``grasp``
    and ``place`` act there; the heightmap must show the world at the same points.
    """
    park_other_blocks(world, keep={0})
    ws = world.workspace
    cx, cy = ws.pixel_to_world(112, 112)
    x, y = cx + d_col * ws.resolution, cy - d_row * ws.resolution
    set_pose(world, 0, (x, y, HALF))
    xs, ys = ws.pixel_grid()
    expected = (np.abs(xs - x) < HALF) & (np.abs(ys - y) < HALF)
    seen = world.observe().ids == 0
    assert np.array_equal(seen, expected), (
        f"block centred at pixel (112+{d_row}, 112+{d_col}): expected rows/cols {bbox(expected)}, "
        f"the heightmap shows {bbox(seen)}"
    )


@pytest.mark.parametrize("z", [HALF, 0.15, 0.30])
def test_top_face_keeps_its_size_at_any_height(world, z):
    park_other_blocks(world, keep={0})
    pixel = (90, 130)
    x, y = world.workspace.pixel_to_world(*pixel)
    set_pose(world, 0, (x, y, z))
    obs = world.observe()
    mask = obs.ids == 0
    assert mask[square(pixel, SIDE_PX // 2 - 1)].all()
    assert not mask[~square(pixel, SIDE_PX // 2 + 1)].any()
    assert obs.depth[mask] == pytest.approx(z + HALF, abs=HEIGHT_TOL)


def test_yawed_block_covers_its_true_footprint(world):
    park_other_blocks(world, keep={0})
    ws = world.workspace
    x, y = ws.pixel_to_world(112, 112)
    yaw = math.radians(30)
    set_pose(world, 0, (x, y, HALF), p.getQuaternionFromEuler([0, 0, yaw]))
    mask = world.observe().ids == 0
    xs, ys = ws.pixel_grid()
    u = (xs - x) * math.cos(yaw) + (ys - y) * math.sin(yaw)
    v = -(xs - x) * math.sin(yaw) + (ys - y) * math.cos(yaw)
    inner = (np.abs(u) < HALF - 2 * ws.resolution) & (np.abs(v) < HALF - 2 * ws.resolution)
    outer = (np.abs(u) < HALF + 2 * ws.resolution) & (np.abs(v) < HALF + 2 * ws.resolution)
    assert mask[inner].all()
    assert not mask[~outer].any()
    assert abs(int(mask.sum()) - SIDE_PX**2) <= 30


def test_block_on_a_block_reads_10cm(world):
    park_other_blocks(world, keep={0, 1})
    pixel = (140, 80)
    x, y = world.workspace.pixel_to_world(*pixel)
    set_pose(world, 0, (x, y, HALF))
    set_pose(world, 1, (x, y, HALF + BLOCK_SIZE))
    obs = world.observe()
    inner = square(pixel, SIDE_PX // 2 - 1)
    assert (obs.ids[inner] == 1).all(), "the top block must hide the one below"
    assert obs.depth[inner] == pytest.approx(2 * BLOCK_SIZE, abs=HEIGHT_TOL)
    assert not (obs.ids == 0).any()


def test_block_colour_in_the_image_matches_its_colour(world):
    park_other_blocks(world, keep={0})
    pixel = (112, 112)
    set_pose(world, 0, (*world.workspace.pixel_to_world(*pixel), HALF))
    obs = world.observe()
    shade = np.median(obs.color[square(pixel, 10)].reshape(-1, 3), axis=0)
    expected = np.array(COLORS[world.blocks[0].color]) * 255
    assert np.abs(shade - expected).max() <= 40, (shade, expected)


def test_every_colour_is_recognisable_in_the_image(world):
    world.reset(4, num_blocks=8)
    obs = world.observe()
    palette = {name: np.array(rgb) * 255 for name, rgb in COLORS.items()}
    for b in world.blocks:
        mask = obs.ids == b.index
        assert abs(int(mask.sum()) - SIDE_PX**2) <= 60, f"{b.color} block shows {mask.sum()} pixels"
        shade = np.median(obs.color[mask], axis=0)
        nearest = min(palette, key=lambda name: float(np.linalg.norm(palette[name] - shade)))
        assert nearest == b.color, f"the {b.color} block looks {nearest} ({shade})"
        assert np.abs(shade - palette[b.color]).max() <= 40
        assert obs.depth[mask] == pytest.approx(BLOCK_SIZE, abs=HEIGHT_TOL)
    assert obs.depth[obs.ids == -1].max() < HEIGHT_TOL


# -- scenes --------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "n"), [(0, 1), (1, 4), (2, 8), (7, 6), (11, 8), (23, 3)])
def test_scene_has_the_requested_blocks_spread_over_the_workspace(world, seed, n):
    world.reset(seed, num_blocks=n)
    ws = world.workspace
    assert len(world.blocks) == n
    assert [b.index for b in world.blocks] == list(range(n))
    assert len(set(world.colors)) == n and set(world.colors) <= set(COLOR_NAMES)
    assert world.spec.seed == seed and world.spec.colors == world.colors
    assert len(world.spec.positions) == len(world.spec.yaws) == n
    states = world.block_states()
    assert [s.color for s in states] == world.colors
    for s, (sx, sy) in zip(states, world.spec.positions):
        x, y, z = s.position
        assert ws.contains(x, y, margin=HALF * math.sqrt(2)), f"{s.color} block at {s.position} is not fully in view"
        assert (x, y) == pytest.approx((sx, sy), abs=1e-3)
        assert z == pytest.approx(HALF, abs=1e-3)
        assert cube_tilt(s.orientation) < math.radians(1)
    for a, b in itertools.combinations(states, 2):
        assert math.dist(a.position[:2], b.position[:2]) >= BLOCK_SIZE * math.sqrt(2)
    assert set(np.unique(world.observe().ids)) == set(range(-1, n))


@pytest.mark.parametrize("seed", [0, 5, 9])
def test_scene_yaws_are_random_and_differ_between_blocks(world, seed):
    world.reset(seed, num_blocks=8)
    yaws = world.spec.yaws
    assert all(-math.pi / 4 <= yaw < math.pi / 4 for yaw in yaws)
    assert min(abs(a - b) for a, b in itertools.combinations(yaws, 2)) > 1e-4
    assert max(yaws) - min(yaws) > 0.3
    for state, yaw in zip(world.block_states(), yaws):
        assert folded_difference(state.yaw, yaw) < 0.01


def test_explicit_colours_are_used_in_order(world):
    colors = ["purple", "red", "gray"]
    world.reset(3, colors=colors)
    assert world.colors == colors and world.spec.colors == colors
    assert [s.color for s in world.block_states()] == colors
    assert world.block("red").index == 1
    world.reset(3, num_blocks=3, colors=colors)
    assert world.colors == colors


def test_constructor_honours_num_blocks():
    with BlockWorld(seed=2, num_blocks=6) as w:
        assert len(w.blocks) == 6 and len(set(w.colors)) == 6


@pytest.mark.parametrize("colors", [["green", "blue"], ["green", "blue", "red", "gray"], list(COLOR_NAMES)])
def test_constructor_with_colours_alone_uses_those_colours(colors):
    with BlockWorld(seed=2, colors=colors) as w:
        assert w.colors == colors


def test_reset_without_num_blocks_keeps_the_count(world):
    world.reset(1, num_blocks=6)
    world.reset(2)
    assert len(world.blocks) == 6


def test_numpy_integer_num_blocks_is_accepted(world):
    world.reset(1, num_blocks=np.int64(3))
    assert len(world.blocks) == 3


# -- determinism ---------------------------------------------------------------------------


def test_separate_worlds_with_one_seed_are_identical_and_stay_identical():
    with BlockWorld(seed=17, num_blocks=4) as a, BlockWorld(seed=17, num_blocks=4) as b:
        assert a.client != b.client
        assert a.spec == b.spec
        assert a.block_states() == b.block_states()
        assert np.array_equal(a.observe().depth, b.observe().depth)
        order = a.colors[::-1]
        ra, rb = Oracle(a).build_stack(order), Oracle(b).build_stack(order)
        assert ra.actions and ra.actions == rb.actions
        assert (ra.success, ra.final) == (rb.success, rb.final)
        assert a.block_states() == b.block_states()
        assert a.sim_steps == b.sim_steps


def test_reset_after_other_actions_reproduces_a_fresh_world(world):
    with BlockWorld(seed=8, num_blocks=4) as fresh:
        initial = fresh.block_states()
        fresh_result = Oracle(fresh).build_stack(fresh.colors)
        fresh_final = fresh.block_states()
    # the shared world has a history: another scene, an episode, a pose change, a held block
    world.reset(3, num_blocks=5)
    Oracle(world).build_row()
    world.reset(8, num_blocks=4)
    assert world.block_states() == initial
    assert oracle_grasp(world, world.colors[1]).success
    world.reset(8, num_blocks=4)
    assert world.held is None
    assert world.block_states() == initial
    result = Oracle(world).build_stack(world.colors)
    assert result.actions == fresh_result.actions
    assert world.block_states() == fresh_final


def test_same_actions_give_the_same_results(world):
    world.reset(12, num_blocks=4)
    first = Oracle(world).build_row()
    first_final = world.block_states()
    world.reset(12, num_blocks=4)
    replay = []
    for action in first.actions:
        act = world.grasp if action.kind == "grasp" else world.place
        replay.append(act(action.pixel, action.angle))
    assert replay == first.actions
    assert world.block_states() == first_final


def test_different_seeds_give_different_scenes(world):
    specs, layouts = [], []
    for seed in range(8):
        world.reset(seed, num_blocks=4)
        specs.append((tuple(world.spec.colors), tuple(world.spec.positions), tuple(world.spec.yaws)))
        layouts.append(tuple(s.position for s in world.block_states()))
    assert len(set(specs)) == len(specs)
    assert len(set(layouts)) == len(layouts)
    assert len({colors for colors, _, _ in specs}) > 1


# -- bad input -----------------------------------------------------------------------------


def _block_pixel(w):
    return w.block_pixel(w.colors[0])


BAD_CALLS = {
    "grasp pixel row -1": (lambda w: w.grasp((-1, 5), 0.0), ["-1", "0 <= row, col < 224"]),
    "grasp pixel col 224": (lambda w: w.grasp((10, 224), 0.0), ["224", "0 <= row, col < 224"]),
    "grasp pixel row 224": (lambda w: w.grasp((224, 10), 0.0), ["224", "0 <= row, col < 224"]),
    "grasp float pixel": (lambda w: w.grasp((3.5, 4), 0.0), ["3.5"]),
    "grasp nan angle": (lambda w: w.grasp(_block_pixel(w), float("nan")), ["nan"]),
    "grasp inf angle": (lambda w: w.grasp(_block_pixel(w), float("inf")), ["inf"]),
    "grasp text angle": (lambda w: w.grasp(_block_pixel(w), "abc"), ["abc"]),
    "place nothing held": (lambda w: w.place((112, 112), 0.0), ["nothing is held"]),
    "place off image": (lambda w: w.place((112, -4), 0.0), ["-4"]),
    "block pink": (lambda w: w.block("pink"), ["pink", *["red", "blue", "green", "yellow"]]),
    "reset 0 blocks": (lambda w: w.reset(1, num_blocks=0), ["num_blocks=0", "1 to 8"]),
    "reset 9 blocks": (lambda w: w.reset(1, num_blocks=9), ["num_blocks=9", "1 to 8"]),
    "reset pink": (lambda w: w.reset(1, colors=["red", "pink"]), ["pink", *COLOR_NAMES]),
    "reset repeated colour": (lambda w: w.reset(1, colors=["red", "red"]), ["red", "distinct"]),
    "reset count mismatch": (lambda w: w.reset(1, num_blocks=3, colors=["red", "blue"]), ["num_blocks=3", "2"]),
}


@pytest.mark.parametrize("name", list(BAD_CALLS))
def test_bad_call_raises_world_error_and_leaves_the_world_usable(world, name):
    call, words = BAD_CALLS[name]
    world.reset(6, colors=["red", "blue", "green", "yellow"])
    before = snapshot(world)
    with pytest.raises(WorldError) as info:
        call(world)
    message = str(info.value)
    for word in words:
        assert word in message, f"{message!r} does not mention {word!r}"
    assert "\n" not in message
    assert snapshot(world) == before, "a rejected call changed the world"
    result = oracle_grasp(world, "green")
    assert result.success and world.held is not None and world.held.color == "green"


def test_unknown_block_colour_lists_the_colours_present(world):
    with pytest.raises(WorldError) as info:
        world.block("pink")
    message = str(info.value)
    assert "'pink'" in message
    for color in world.colors:
        assert color in message
    for color in set(COLOR_NAMES) - set(world.colors):
        assert color not in message, f"{color} is not in this scene but the message offers it"


def test_grasp_while_holding_raises_and_keeps_the_block(world):
    color = world.colors[2]
    assert oracle_grasp(world, color).success
    before = snapshot(world)
    with pytest.raises(WorldError, match=f"holding the {color} block"):
        world.grasp(world.block_pixel(world.colors[0]), 0.0)
    assert snapshot(world) == before
    assert world.held.color == color


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"num_blocks": 0}, ["num_blocks=0", "1 to 8"]),
        ({"num_blocks": 9}, ["num_blocks=9", "1 to 8"]),
        ({"colors": ["red", "green", "pink"]}, ["'pink'", *COLOR_NAMES]),
        ({"colors": []}, ["colors=[]", "1 to 8"]),  # an empty world (issue 27)
        ({"colors": "red"}, ["'red'", "one string"]),
    ],
)
def test_bad_constructor_arguments_raise_world_error(kwargs, words):
    with pytest.raises(WorldError) as info:
        BlockWorld(seed=0, **kwargs)
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize(
    "kwargs", [{"num_blocks": 0}, {"num_blocks": 9}, {"colors": ["red", "green", "pink"]}], ids=str
)
def test_bad_constructor_arguments_leak_no_pybullet_client(kwargs):
    before = connected_clients()
    with pytest.raises(WorldError):
        BlockWorld(seed=0, **kwargs)
    assert connected_clients() == before, "the failed BlockWorld left its PyBullet client connected"


def test_closing_a_world_twice_leaves_the_world_that_reused_its_client_id():
    first = BlockWorld(seed=0, num_blocks=2)
    first.close()
    with BlockWorld(seed=1, num_blocks=2) as second:
        assert second.client == first.client  # PyBullet hands the freed id to the next connection
        first.close()
        assert p.isConnected(second.client), "the second close of the first world disconnected the second"
        second.observe()


@pytest.mark.parametrize("seed", [-1, 1.5, "a", None], ids=repr)
def test_bad_seed_raises_world_error_and_keeps_the_scene(world, seed):
    before = snapshot(world)
    with pytest.raises(WorldError) as info:
        world.reset(seed)
    assert repr(seed) in str(info.value)
    assert snapshot(world) == before


# -- grasp and place -----------------------------------------------------------------------


def test_grasp_on_empty_table_closes_on_nothing(world):
    before = world.block_states()
    pixel = free_pixel(world)
    result = world.grasp(pixel, 0.3)
    assert result.kind == "grasp" and result.pixel == pixel and result.angle == pytest.approx(0.3)
    assert result.success is False and result.color is None
    assert world.held is None
    for a, b in zip(before, world.block_states()):
        assert math.dist(a.position, b.position) < 1e-3
    assert oracle_grasp(world, world.colors[0]).success


def test_grasp_then_place_moves_the_block(world):
    color = world.colors[1]
    index = world.block(color).index
    target = free_pixel(world)

    grasp = oracle_grasp(world, color)
    assert grasp.kind == "grasp" and grasp.success and grasp.color == color
    assert world.held is not None and world.held.color == color and world.held.index == index
    assert world.block_states()[index].position[2] > 0.2, "the held block is lifted with the gripper"
    assert index not in world.observe().ids, "the gripper waits out of view with the block"

    place = world.place(target, grasp.angle)
    assert place.kind == "place" and place.success and place.color == color and place.pixel == target
    assert world.held is None
    state = world.block_states()[index]
    tx, ty = world.workspace.pixel_to_world(*target)
    assert math.hypot(state.position[0] - tx, state.position[1] - ty) <= HALF
    assert state.position[2] == pytest.approx(HALF, abs=2e-3)
    assert cube_tilt(state.orientation) < math.radians(5)
    assert place.position == pytest.approx(state.position)
    obs = world.observe()
    assert obs.ids[target] == index
    assert obs.depth[target] == pytest.approx(BLOCK_SIZE, abs=HEIGHT_TOL)

    with pytest.raises(WorldError, match="nothing is held"):
        world.place(target, 0.0)


def test_place_on_a_block_stacks_it(world):
    base, top = world.colors[0], world.colors[3]
    grasp = oracle_grasp(world, top)
    assert grasp.success
    place = world.place(world.block_pixel(base), grasp.angle)
    assert place.success
    states = world.block_states()
    assert tasks.stack_colors(states) == [base, top]
    assert states[world.block(top).index].position[2] == pytest.approx(HALF + BLOCK_SIZE, abs=3e-3)


def off_centre_grasp(world: BlockWorld, color: str, offset_pixels: int = 5):
    """Grasp ``color`` a few pixels from its centre across the closing direction, so it sits off-centre in the hand.

    (Along the closing direction the fingers push the block back to the middle.)
    """
    states = world.block_states()
    angle = grasp_angle(states, world.block(color).index)
    row, col = world.block_pixel(color)
    d_row, d_col = round(offset_pixels * math.cos(angle)), round(offset_pixels * math.sin(angle))
    return world.grasp((row + d_row, col + d_col), angle)


@pytest.mark.parametrize("anchor", ["gripper", "block"])
def test_place_anchor_decides_what_lands_on_the_pixel(world, anchor):
    color = world.colors[2]
    grasp = off_centre_grasp(world, color)
    assert grasp.success
    target = free_pixel(world)
    tx, ty = world.workspace.pixel_to_world(*target)
    offset = math.hypot(*world._held_offset(grasp.angle))
    place = world.place(target, grasp.angle, anchor=anchor)
    bx, by, _ = world.block_states()[world.block(color).index].position
    landing = math.hypot(bx - tx, by - ty)
    if anchor == "block":
        assert landing < 0.004, f"the block's centre lands {landing * 100:.2f} cm from the pixel"
    else:
        assert offset > 0.005, "the grasp should hold the block off-centre for this test to mean anything"
        assert landing == pytest.approx(offset, abs=0.004), "with the gripper anchor the block lands off by its offset"
    assert place.success


def test_unknown_place_anchor_is_refused_before_anything_moves(world):
    with pytest.raises(WorldError, match="unknown place anchor 'centre'; expected one of gripper, block"):
        BlockWorld(seed=0, num_blocks=1, place_anchor="centre")
    assert oracle_grasp(world, world.colors[0]).success
    before = world.block_states()
    with pytest.raises(WorldError, match="unknown place anchor"):
        world.place(free_pixel(world), 0.0, anchor="centre")
    assert world.held is not None and world.block_states() == before


# -- falling off the table -----------------------------------------------------------------


@pytest.mark.parametrize(
    "position",
    [
        (TABLE_X[1] + 0.05, 0.0, 0.1),
        (0.5, TABLE_Y[0] - 0.05, 0.1),
        (0.5, TABLE_Y[1] + 0.05, 0.1),
        (TABLE_X[1] + 0.01, 0.1, HALF),  # more than half over the edge
    ],
)
def test_block_beyond_the_table_edge_falls_off(world, position):
    set_pose(world, 2, position)
    world._settle()
    world._settle()
    states = world.block_states()
    assert tasks.off_table(states) == [2]
    assert states[2].position[2] < OFF_TABLE_Z


def test_block_dropped_onto_the_table_stays_on_it(world):
    set_pose(world, 2, (TABLE_X[1] - 0.05, 0.0, 0.1))
    world._settle()
    world._settle()
    states = world.block_states()
    assert tasks.off_table(states) == []
    assert states[2].position[2] == pytest.approx(HALF, abs=2e-3)
