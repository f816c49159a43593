"""Tests for lgm_lite.viz: observation figures, the replay recorder and HTML page, and the meshcat mirror."""

from __future__ import annotations

import base64
import json
import math
import os
import re
import struct
import subprocess
import sys
import warnings

import numpy as np
import pybullet as p
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lgm_lite.viz import MeshcatMirror, ReplayRecorder, overlay_mask, save_observation_png, show_observation
from lgm_lite.viz.plots import DPI, FIGSIZE
from lgm_lite.viz.replay import viewer_js
from lgm_lite.world import BlockWorld
from lgm_lite.world.oracle import grasp_angle
from lgm_lite.world.scene import TIME_STEP

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk (after checking the signature)."""
    with open(path, "rb") as handle:
        head = handle.read(24)
    assert head[:8] == PNG_SIGNATURE
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def mesh_links(world: BlockWorld) -> list[int]:
    """Panda links that carry a mesh, straight from PyBullet."""
    shapes = p.getVisualShapeData(world.robot.body_id, physicsClientId=world.client)
    return [s[1] for s in shapes if s[2] == p.GEOM_MESH]


def stack_once(world: BlockWorld, on_action=None):
    """Grasp the second block and put it on the first; returns the two ActionResults."""
    top, base = world.colors[1], world.colors[0]
    angle = grasp_angle(world.block_states(), world.block(top).index)
    grasp = world.grasp(world.block_pixel(top), angle)
    if on_action:
        on_action(grasp)
    place = world.place(world.block_pixel(base), angle)
    if on_action:
        on_action(place)
    return grasp, place


@pytest.fixture(scope="module")
def world():
    with BlockWorld(seed=0, num_blocks=3) as w:
        yield w


# -- matplotlib views ------------------------------------------------------------------
def test_import_does_not_load_meshcat():
    code = "import sys, lgm_lite.viz; print('meshcat' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_save_observation_png_writes_a_valid_image_of_the_figure_size(tmp_path, world):
    target = tmp_path / "figs" / "obs.png"
    written = save_observation_png(world.observe(), target, colors=world.colors)
    assert written == target
    assert png_size(target) == (int(FIGSIZE[0] * DPI), int(FIGSIZE[1] * DPI))
    from PIL import Image

    with Image.open(target) as image:
        image.verify()
    # overwriting goes through a temporary file, which does not linger
    save_observation_png(world.observe(), target, dpi=50)
    assert png_size(target) == (int(FIGSIZE[0] * 50), int(FIGSIZE[1] * 50))
    assert sorted(os.listdir(target.parent)) == ["obs.png"]


def test_show_observation_draws_three_panels_a_colour_bar_and_a_colour_legend(world):
    fig = Figure()
    axes = fig.subplots(1, 3)
    obs = world.observe()
    out = show_observation(obs, axes=axes, title="seed 0", colors=world.colors)
    assert out is fig
    assert len(fig.axes) == 4  # three panels and the heightmap's colour bar
    assert "(m)" in fig.axes[3].get_ylabel()
    legend = [t.get_text() for t in axes[2].get_legend().get_texts()]
    assert legend == [f"{i}: {c}" for i, c in enumerate(world.colors)]
    depth_image = axes[1].get_images()[0]
    assert depth_image.get_clim()[1] >= float(obs.depth.max()) > 0.04
    assert fig.get_suptitle() == "seed 0"


def test_overlay_mask_tints_only_the_masked_pixels():
    fig = Figure(figsize=(2, 2), dpi=50)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    image = np.zeros((10, 10, 3))
    mask = np.zeros((10, 10), dtype=bool)
    mask[:, :5] = True
    overlay_mask(ax, image, mask, color=(1.0, 0.0, 0.0), alpha=1.0)
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba())[..., :3]
    h, w = pixels.shape[:2]
    assert tuple(pixels[h // 2, w // 4]) == (255, 0, 0)
    assert tuple(pixels[h // 2, 3 * w // 4]) == (0, 0, 0)
    with pytest.raises(ValueError, match="expected them to agree"):
        overlay_mask(ax, image, np.zeros((4, 4), dtype=bool))


# -- the replay recorder -----------------------------------------------------------------
@pytest.fixture(scope="module")
def episode():
    """One grasp and one place, recorded live (record_action) and afterwards (record_actions)."""
    with BlockWorld(seed=0, num_blocks=3) as w:
        start = [s.position for s in w.block_states()]
        live = ReplayRecorder(w).start()
        later = ReplayRecorder(w).start()
        results = stack_once(w, on_action=live.record_action)
        later.record_actions(results)
        live.stop()
        later.stop()
        yield w, live, later, results, start


def test_recorder_captures_the_motion_of_a_grasp_and_place(episode):
    world, rec, _, (grasp, place), start = episode
    assert grasp.success and place.success
    assert len(rec.frames) > 20
    times = rec.times
    assert np.all(np.diff(times) >= 0)
    assert times[-1] == pytest.approx(world.sim_steps * TIME_STEP)
    # the last frame is the world's final state, block by block
    for (pos, orn), state in zip(rec.block_poses(-1), world.block_states()):
        np.testing.assert_allclose(pos, state.position, atol=1e-9)
        np.testing.assert_allclose(orn, state.orientation, atol=1e-9)
    # the first frame is where the blocks started, and the moved block was lifted in between
    for (pos, _), first in zip(rec.block_poses(0), start):
        np.testing.assert_allclose(pos, first, atol=1e-9)
    moved = world.block(grasp.color).index
    heights = [rec.block_poses(i)[moved][0][2] for i in range(len(rec.frames))]
    assert max(heights) > 0.1


def test_recorder_notes_actions_at_the_frames_they_end(episode):
    _, live, later, (grasp, place), _ = episode
    assert [m.label for m in live.actions] == [f"grasp {grasp.color} ✓", f"place {place.color} ✓"]
    first, second = (m.frame for m in live.actions)
    assert 0 < first < second == len(live.frames) - 1
    # actions noted afterwards, from their sim_steps, land on the last keyframe before each one ended
    for now, after in zip(live.actions, later.actions):
        gap = live.frames[now.frame].time - later.frames[after.frame].time
        assert 0 <= gap < 8 * TIME_STEP
    assert later.actions[-1].frame == len(later.frames) - 1


def test_recorder_stores_link_frames_with_the_panda_base_at_its_urdf_origin(episode):
    world, rec, *_ = episode
    paths = rec.part_paths()
    assert sum(path.startswith("robot/") for path in paths) == len(mesh_links(world))
    base = rec.frames[-1].poses[paths.index("robot/panda_link0")]
    # PyBullet reports the base at its centre of mass, 5 cm up; the mesh frame is the URDF origin
    com = p.getBasePositionAndOrientation(world.robot.body_id, physicsClientId=world.client)[0]
    assert com[2] == pytest.approx(0.05)
    np.testing.assert_allclose(base, [0, 0, 0, 0, 0, 0, 1], atol=1e-9)


def test_recorder_stops_listening_and_ignores_a_reset_scene():
    with BlockWorld(seed=2, num_blocks=2) as w:
        rec = ReplayRecorder(w).start()
        rec.stop()
        count = len(rec.frames)
        w.grasp(w.block_pixel(w.colors[0]), 0.0)
        assert len(rec.frames) == count
        rec.start()
        with pytest.warns(UserWarning, match="reset"):
            w.reset(seed=3, num_blocks=1)
        assert len(rec.frames) == 1
        rec.stop()


def test_recorder_keeps_time_increasing_across_a_reset_to_the_same_scene():
    with BlockWorld(seed=2, num_blocks=2) as w, warnings.catch_warnings():
        warnings.simplefilter("error")  # the same scene again: no warning, nothing dropped
        rec = ReplayRecorder(w).start()
        w.grasp(w.block_pixel(w.colors[0]), 0.0)
        count = len(rec.frames)
        w.reset(seed=2, num_blocks=2)
        rec.stop()
        assert len(rec.frames) > count
        assert np.all(np.diff(rec.times) >= 0)


def replay_data(page: str) -> dict:
    match = re.search(r'<script id="lgm-replay-data" type="application/json">(.*?)</script>', page, re.S)
    assert match is not None
    return json.loads(match.group(1))


def test_html_replay_is_self_contained_small_and_complete(tmp_path, episode):
    world, rec, *_ = episode
    target = tmp_path / "replay.html"
    assert rec.to_html(target, title="stack <one>") == target
    assert os.listdir(tmp_path) == ["replay.html"]
    page = target.read_text(encoding="utf-8")
    assert target.stat().st_size < 3_000_000
    assert viewer_js() in page  # meshcat's viewer, inlined
    assert not re.search(r"<script[^>]*\bsrc\s*=", page, re.I)
    assert not re.search(r"<link\b", page, re.I)
    assert "<title>stack &lt;one&gt;</title>" in page
    assert page.count("</script>") == 3  # viewer, data, player: nothing can close an element early
    data = replay_data(page)
    objects = [c["path"] for c in data["setup"] if c["type"] == "set_object"]
    blocks = [path for path in objects if "/lgm/blocks/" in path]
    links = [path for path in objects if "/lgm/robot/" in path]
    assert len(blocks) == len(world.blocks) and len(set(blocks)) == len(blocks)
    assert len(links) == len(mesh_links(world)) and len(set(links)) == len(links)
    assert sum(path.endswith("/lgm/table/visual") for path in objects) == 1
    set_objects = [c for c in data["setup"] if c["type"] == "set_object"]
    meshes = [c["object"]["geometries"][0] for c in set_objects if "/lgm/robot/" in c["path"]]
    assert len(meshes) == len(links)
    assert all(g["type"].startswith("_meshfile") and g["format"] == "obj" and "\nf " in g["data"] for g in meshes)
    assert len(data["times"]) == len(data["poses"]) == len(rec.frames)
    assert all(len(frame) == 7 * len(data["paths"]) for frame in data["poses"])
    assert [a["label"] for a in data["actions"]] == [m.label for m in rec.actions]
    final = np.array(data["poses"][-1]).reshape(-1, 7)
    for (pos, _), state in zip(rec.block_poses(-1), world.block_states()):
        assert any(np.allclose(row[:3], state.position, atol=1e-4) for row in final)
        assert np.allclose(pos, state.position)


def test_html_replay_refuses_an_empty_recording(tmp_path, world):
    with pytest.raises(RuntimeError, match="start"):
        ReplayRecorder(world).to_html(tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


# -- the live meshcat mirror -------------------------------------------------------------
def server_commands(mirror: MeshcatMirror) -> list[dict]:
    """The commands the meshcat server holds for its scene, decoded from its static page."""
    import umsgpack

    page = mirror.vis.static_html()
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', page)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def block_translations(commands: list[dict]) -> dict[str, np.ndarray]:
    out = {}
    for c in commands:
        if c["type"] == "set_transform" and re.fullmatch(r"/meshcat/lgm/blocks/[^/]+", c["path"]):
            out[c["path"].rsplit("/", 1)[1]] = np.array(c["matrix"][12:15])
    return out


def assert_blocks_drawn_where_they_are(mirror: MeshcatMirror) -> None:
    drawn = block_translations(server_commands(mirror))
    world = mirror.world
    assert sorted(drawn) == sorted(f"{b.index}_{b.color}" for b in world.blocks)
    for block, state in zip(world.blocks, world.block_states()):
        np.testing.assert_allclose(drawn[f"{block.index}_{block.color}"], state.position, atol=1e-6)


@pytest.fixture(scope="module")
def mirror():
    with BlockWorld(seed=1, num_blocks=3) as w:
        m = MeshcatMirror(w)
        try:
            yield m
        finally:
            m.close()


def test_mirror_draws_every_block_and_link_where_pybullet_has_them(mirror):
    commands = server_commands(mirror)
    objects = [c["path"] for c in commands if c["type"] == "set_object"]
    assert sum("/lgm/robot/" in path for path in objects) == len(mesh_links(mirror.world))
    assert sum("/lgm/blocks/" in path for path in objects) == len(mirror.world.blocks)
    assert sum("/lgm/workspace/" in path for path in objects) == 4
    assert_blocks_drawn_where_they_are(mirror)
    assert mirror.update() == 0  # nothing moved: nothing re-sent
    assert mirror.url().startswith("http://127.0.0.1:")
    assert "iframe" in mirror.jupyter_cell().data


def test_mirror_follows_a_grasp_live(mirror):
    world = mirror.world
    sends = []
    original = mirror.vis.window.send
    mirror.vis.window.send = lambda command: (sends.append(command), original(command))[1]
    try:
        mirror.attach()
        top = world.colors[1]
        grasp = world.grasp(world.block_pixel(top), grasp_angle(world.block_states(), world.block(top).index))
    finally:
        mirror.detach()
        mirror.vis.window.send = original
    assert grasp.success
    held = world.block(grasp.color).index
    assert world.block_states()[held].position[2] > 0.2  # carried up to the home pose
    assert len(sends) > 50
    assert_blocks_drawn_where_they_are(mirror)


def test_mirror_rebuilds_after_the_world_is_reset(mirror):
    world = mirror.world
    before = mirror.rebuilds
    mirror.attach()
    try:
        world.reset(seed=5, num_blocks=2)  # the reset's home move reaches the mirror as a keyframe
    finally:
        mirror.detach()
    assert mirror.rebuilds == before + 1
    assert_blocks_drawn_where_they_are(mirror)


def test_mirror_close_stops_its_server():
    with BlockWorld(seed=0, num_blocks=1) as w:
        m = MeshcatMirror(w).attach()
        proc = m.vis.window.server_proc
        assert proc.poll() is None
        m.close()
        assert proc.poll() is not None
        assert not m.attached
        assert m.update() == 0
        w.grasp(w.block_pixel(w.colors[0]), math.pi / 4)  # no listener left to fail
