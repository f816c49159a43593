"""The split of ``world/scene.py``, ``guide/fusion.py`` and ``commands/recording.py`` into smaller modules
(issue 25) keeps their public API: ``BlockWorld`` has the same methods, properties and signatures, and every
name the rest of the repository imports from the three old modules still imports from there, as the same object
as in its new module. Nothing here builds a scene."""

from __future__ import annotations

import importlib
import inspect

import pytest

from lgm_lite.world.building import BuildingMixin
from lgm_lite.world.observation import ObservationMixin
from lgm_lite.world.primitives import PrimitivesMixin
from lgm_lite.world.scene import BlockWorld
from lgm_lite.world.state import StateMixin

BLOCK_WORLD_METHODS = {
    "__init__": "(self, seed: 'int' = 0, num_blocks: 'int | None' = None, colors: 'Sequence[str] | None' = None, "
    "workspace: 'Workspace | None' = None, place_anchor: 'str' = 'gripper', "
    "domain: 'str | ShiftedDomain | None' = None) -> 'None'",  # the observation domain (issue 28) was added since
    "__enter__": "(self) -> 'BlockWorld'",
    "__exit__": "(self, *exc) -> 'None'",
    "_approach_height": "(self, x: 'float', y: 'float', floor: 'float') -> 'float'",
    "_attach": "(self, block: 'Block') -> 'None'",
    "_box": "(self, half_extents: 'Sequence[float]', position: 'Sequence[float]', rgba: 'Sequence[float]', "
    "mass: 'float', yaw: 'float' = 0.0, visual_half_extents: 'Sequence[float] | None' = None, "
    "visual_offset: 'Sequence[float]' = (0.0, 0.0, 0.0)) -> 'int'",
    "_build": "(self) -> 'None'",
    "_close_fingers": "(self) -> 'Block | None'",
    "_emit": "(self) -> 'None'",
    "_go_home": "(self, angle: 'float') -> 'None'",
    "_gripper_contact_force": "(self) -> 'float'",
    "_held_offset": "(self, angle: 'float') -> 'tuple[float, float]'",
    "_move_linear": "(self, target: 'tuple[float, float, float]', angle: 'float', guard: 'bool' = False) "
    "-> 'tuple[int, bool]'",
    "_release": "(self) -> 'None'",
    "_sample_positions": "(self, rng: 'np.random.Generator', count: 'int') -> 'list[tuple[float, float]]'",
    "_settle": "(self, max_steps: 'int' = 240) -> 'int'",
    "_step": "(self, n: 'int', stop: 'Callable[[], bool] | None' = None) -> 'int'",
    "_still_holding": "(self, block: 'Block') -> 'bool'",
    "_surface_height": "(self, x: 'float', y: 'float', half_width: 'float', yaw: 'float' = 0.0) -> 'float'",
    "_tcp_above_block_bottom": "(self) -> 'float'",
    "_teleport": "(self, position: 'tuple[float, float, float]', angle: 'float', fingers: 'float | None' = None) "
    "-> 'None'",
    "add_listener": "(self, callback: 'Callable[[BlockWorld], None]') -> 'None'",
    "block": "(self, color: 'str') -> 'Block'",
    "block_pixel": "(self, color: 'str') -> 'tuple[int, int]'",
    "block_states": "(self) -> 'list[BlockState]'",
    "close": "(self) -> 'None'",
    "grasp": "(self, pixel: 'tuple[int, int]', angle: 'float') -> 'ActionResult'",
    "observe": "(self) -> 'Observation'",
    "place": "(self, pixel: 'tuple[int, int]', angle: 'float', anchor: 'str | None' = None) -> 'ActionResult'",
    "place_blocks": "(self, positions: 'Sequence[Sequence[float]]', orientations: 'Sequence[Sequence[float]]', "
    "names: 'Sequence[str] | None' = None, rgba: 'Sequence[Sequence[float]] | None' = None, "
    "size: 'float' = 0.05) -> 'None'",
    "remove_listener": "(self, callback: 'Callable[[BlockWorld], None]') -> 'None'",
    "reset": "(self, seed: 'int', num_blocks: 'int | None' = None, colors: 'Sequence[str] | None' = None) -> 'None'",
    "restore": "(self, snapshot: 'dict') -> 'None'",
    "snapshot": "(self) -> 'dict'",
    "step_physics": "(self, steps: 'int') -> 'int'",
    "use_scene_draw": "(self, scene_seed: 'int') -> 'None'",
}
BLOCK_WORLD_PROPERTIES = {"blocks", "colors", "held"}

REEXPORTS = {
    "lgm_lite.world.scene": {
        "lgm_lite.world.building": "BLOCK_FRICTION BLOCK_MASS DEFAULT_BLOCKS EDGE_MARGIN FLOOR_RGBA FLOOR_Z "
        "MIN_SEPARATION OFF_TABLE_Z TABLE_RGBA TABLE_THICKNESS TABLE_X TABLE_Y SceneSpec _check_scene_args",
        "lgm_lite.world.primitives": "APPROACH APPROACH_SPEED CONTACT_STOP_FORCE FINGER_LENGTH GRASP_DEPTH "
        "HAND_REACH LIFT MIN_TCP_HEIGHT PLACE_ANCHORS RELEASE_CLEARANCE RELEASE_GAP TIME_STEP ActionResult "
        "check_place_anchor",
        "lgm_lite.world.state": "Block BlockState cube_bottom cube_tilt cube_yaw",
    },
    "lgm_lite.guide.fusion": {
        "lgm_lite.guide.binary_masks": "BLOCK_MARGIN ROW_PLACE_THRESHOLD argmax_patch block_mask erode "
        "select_block threshold_mask to_action_grid upsample",
        "lgm_lite.guide.row_rules": "EDGE_MARGIN ROW_LINE_TOLERANCE ROW_PLACE_MARGIN ROW_SLOT_CLEARANCE "
        "block_distance roomy_row_place row_place_band row_place_candidates row_place_mask row_room",
    },
    "lgm_lite.commands.recording": {
        "lgm_lite.commands.pairs": "NEXT_TO_DISTANCE EnoughPairs Pair PairRecorder _Before nearest_block on_table "
        "second_block state_poses support_block",
        "lgm_lite.commands.exploring": "ExplorationNoise ExploringWorld OutOfView",
        "lgm_lite.commands.sources": "SOURCES SPOTQ_EPSILON SPOTQ_THREADS RecordingError _set_threads "
        "check_row_start checkpoint_path default_source load_spotq resolve_source",
    },
}
STAYING = {
    "lgm_lite.world.scene": "BlockWorld",
    "lgm_lite.guide.fusion": "PRIMITIVES Fusion fuse language_mask mask_method masked_q",
    "lgm_lite.commands.recording": "ACTIONS_PER_PAIR MAX_EPISODE_ACTIONS ORACLE_MAX_ACTIONS SCENES Scene "
    "oracle_episode record_pairs scene_seed spotq_episode start_rows_on_centre_face",
}


def test_block_world_keeps_its_methods_properties_and_signatures():
    names = {n for n in dir(BlockWorld) if n not in dir(object) or n in BLOCK_WORLD_METHODS}
    names -= {"__dict__", "__module__", "__weakref__", "__annotations__"}
    assert names == set(BLOCK_WORLD_METHODS) | BLOCK_WORLD_PROPERTIES
    for name, signature in BLOCK_WORLD_METHODS.items():
        assert str(inspect.signature(getattr(BlockWorld, name))) == signature, name
    for name in BLOCK_WORLD_PROPERTIES:
        assert isinstance(inspect.getattr_static(BlockWorld, name), property), name


def test_each_block_world_method_is_defined_exactly_once():
    parts = (BlockWorld, BuildingMixin, PrimitivesMixin, ObservationMixin, StateMixin)
    assert BlockWorld.__mro__[1:5] == parts[1:]
    owners = {}
    for part in parts:
        for name, value in vars(part).items():
            if callable(value) or isinstance(value, property):
                assert name not in owners, f"{name} in both {owners.get(name)} and {part.__name__}"
                owners[name] = part.__name__
    assert set(owners) == set(BLOCK_WORLD_METHODS) | BLOCK_WORLD_PROPERTIES


@pytest.mark.parametrize("old", sorted(REEXPORTS))
def test_the_old_modules_re_export_what_moved(old):
    module = importlib.import_module(old)
    for new, names in REEXPORTS[old].items():
        moved = importlib.import_module(new)
        for name in names.split():
            assert getattr(module, name) is getattr(moved, name), f"{old}.{name} is not {new}.{name}"
    for name in STAYING[old].split():
        value = getattr(module, name)
        if inspect.isclass(value) or inspect.isfunction(value):
            assert value.__module__ == old, name
