"""What the 3D views draw: the simulation environment of paper App. B.2, Fig. 5.

A :class:`SceneModel` lists the parts of a :class:`~lgm_lite.world.BlockWorld`
to draw (the table, each block, each Panda link and a thin outline of the
0.448 m workspace), reads their poses from PyBullet, and turns them into
meshcat commands. :class:`~lgm_lite.viz.MeshcatMirror` sends those commands to a
live meshcat server; :class:`~lgm_lite.viz.ReplayRecorder` embeds them in an
offline HTML file. meshcat itself is imported only inside the functions that
build commands, so importing this module starts nothing.

Every part is a scene node whose transform is its link's URDF frame (a block's
or the table's base frame), with the geometry on a child node ``visual`` that
carries the fixed local visual frame and mesh scale. Only node transforms
change from frame to frame.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pybullet as p

from lgm_lite.world.colors import COLORS
from lgm_lite.world.scene import BlockWorld

if TYPE_CHECKING:  # pragma: no cover - typing only
    from meshcat.path import Path

Pose = tuple[tuple[float, float, float], tuple[float, float, float, float]]
IDENTITY_POSE: Pose = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))

LINK_COLOR = 0xE4E4E4
"""The Panda's links: light gray (PyBullet renders them transparent, so the viewer picks its own colours)."""
JOINT_COLOR = 0x9A9A9A
"""The wrist flange (link 7), a shade darker so the wrist reads clearly."""
FINGER_COLOR = 0x2B2B2B
"""The two fingers: dark, as on the real gripper."""
TABLE_COLOR = 0xD1CCC2
"""The table, if PyBullet draws it transparent."""
WORKSPACE_COLOR = 0x1E1E1E
WORKSPACE_LINE = 0.003
"""Width (m) of the strips that outline the camera's workspace on the table top."""
WORKSPACE_RAISE = 0.0008
"""The outline sits this far above the table top so that it does not flicker against it."""

GEOM_BOX = p.GEOM_BOX
GEOM_MESH = p.GEOM_MESH


@dataclass(frozen=True)
class Part:
    """One drawn object: a box or a mesh on its own scene node.

    ``path`` is the node below the scene root (``"blocks/0_red"``, ``"robot/panda_link3"``);
    ``size`` is a box's full extents or a mesh's scale, in metres. ``body``/``link`` say
    where the node's pose comes from (``body=None`` for a fixed overlay); ``pose`` is the
    fixed pose of a part that does not move, ``offset`` the local visual frame.
    """

    path: str
    kind: str
    size: tuple[float, float, float]
    color: int
    body: int | None = None
    link: int = -1
    mesh_file: str = ""
    opacity: float = 1.0
    moves: bool = True
    offset: Pose = IDENTITY_POSE
    pose: Pose | None = None


@dataclass
class SceneModel:
    """The parts of one built scene and how to read their poses; see :func:`build_scene_model`."""

    client: int
    parts: list[Part]
    signature: tuple
    base_inertia: dict[int, Pose] = field(default_factory=dict)
    """Per body, the base's local inertial frame: PyBullet reports base poses at the centre of mass."""

    @property
    def moving(self) -> list[Part]:
        """The parts whose pose changes: blocks and Panda links, in :attr:`parts` order."""
        return [part for part in self.parts if part.moves]

    def read_poses(self) -> np.ndarray:
        """World pose of every moving part's node, as rows ``(x, y, z, qx, qy, qz, qw)``."""
        moving = self.moving
        out = np.empty((len(moving), 7))
        by_body: dict[int, list[tuple[int, int]]] = {}
        for row, part in enumerate(moving):
            by_body.setdefault(int(part.body), []).append((row, part.link))
        for body, rows in by_body.items():
            links = [link for _, link in rows if link >= 0]
            states = (
                p.getLinkStates(body, links, computeForwardKinematics=True, physicsClientId=self.client)
                if links
                else []
            )
            frames = {link: (state[4], state[5]) for link, state in zip(links, states)}
            for row, link in rows:
                pos, orn = frames[link] if link >= 0 else self._base_frame(body)
                out[row, :3] = pos
                out[row, 3:] = orn
        return out

    def _base_frame(self, body: int) -> Pose:
        com_pos, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return base_frame_from_com(com_pos, com_orn, self.base_inertia.get(body, IDENTITY_POSE))


def base_frame_from_com(com_pos: Sequence[float], com_orn: Sequence[float], inertial: Pose) -> Pose:
    """The base's URDF frame from its centre-of-mass pose and its local inertial frame.

    ``getBasePositionAndOrientation`` returns ``world_T_com``; the inertial frame is
    ``urdf_T_com``; so ``world_T_urdf = world_T_com * inverse(urdf_T_com)``. Bodies made
    with ``createMultiBody`` (table, blocks) have an identity inertial frame: their pose
    is passed through untouched, without PyBullet's single-precision round trip.
    """
    if tuple(inertial[0]) == (0.0, 0.0, 0.0) and tuple(inertial[1]) == (0.0, 0.0, 0.0, 1.0):
        return tuple(com_pos), tuple(com_orn)
    inv_pos, inv_orn = p.invertTransform(*inertial)
    pos, orn = p.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
    return tuple(pos), tuple(orn)


def world_signature(world: BlockWorld) -> tuple:
    """Changes whenever :meth:`BlockWorld.reset` builds a different scene (body ids or colours)."""
    blocks = tuple((b.index, b.body_id, b.color) for b in world.blocks)
    return (world.client, world.robot.body_id, world.table_id, blocks)


# -- building the model ------------------------------------------------------------
def build_scene_model(world: BlockWorld, collision_meshes: bool = True) -> SceneModel:
    """List what to draw for ``world``: table, workspace outline, blocks and Panda links.

    With ``collision_meshes`` the Panda is drawn with its small collision meshes
    (about 0.4 MB in all) instead of its detailed visual meshes (about 9 MB).
    The floor, 60 cm below the table, is left out.
    """
    client = world.client
    parts = [_table_part(world)]
    parts += _workspace_parts(world)
    parts += [_block_part(world, block.index) for block in world.blocks]
    parts += _robot_parts(world, collision_meshes)
    bodies = {world.robot.body_id, world.table_id, *(b.body_id for b in world.blocks)}
    inertia = {body: _inertial_frame(client, body) for body in bodies}
    return SceneModel(client=client, parts=parts, signature=world_signature(world), base_inertia=inertia)


def _inertial_frame(client: int, body: int) -> Pose:
    info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    return tuple(info[3]), tuple(info[4])


def _box_shape(client: int, body: int) -> tuple[tuple[float, float, float], Pose]:
    """Full extents and pose (relative to the base's URDF frame) of a body's box.

    The collision box is used, not the visual one: the world draws the table only
    over the workspace for its camera, but the table is larger than that.
    """
    for shape in p.getCollisionShapeData(body, -1, physicsClientId=client):
        if shape[2] == GEOM_BOX:
            # collision frames are relative to the centre of mass: move them to the URDF frame
            pos, orn = p.multiplyTransforms(*_inertial_frame(client, body), shape[5], shape[6])
            return tuple(float(v) for v in shape[3]), (tuple(pos), tuple(orn))
    raise ValueError(f"body {body} has no box collision shape; expected the table or a block")


def _visual_rgb(client: int, body: int, default: int) -> int:
    for shape in p.getVisualShapeData(body, physicsClientId=client):
        if shape[1] == -1 and shape[7][3] > 0:
            return _rgb_hex(shape[7])
    return default


def _rgb_hex(rgb: Sequence[float]) -> int:
    r, g, b = (int(round(min(max(float(v), 0.0), 1.0) * 255)) for v in rgb[:3])
    return (r << 16) | (g << 8) | b


def _table_part(world: BlockWorld) -> Part:
    client, body = world.client, world.table_id
    extents, offset = _box_shape(client, body)
    com = p.getBasePositionAndOrientation(body, physicsClientId=client)
    pose = base_frame_from_com(*com, _inertial_frame(client, body))
    color = _visual_rgb(client, body, TABLE_COLOR)
    return Part("table", "box", extents, color, body=body, moves=False, offset=offset, pose=pose)


def _workspace_parts(world: BlockWorld) -> list[Part]:
    """Four thin strips along the edges of the camera's square workspace (0.448 m on a side)."""
    ws = world.workspace
    z = WORKSPACE_RAISE
    size, w = ws.size, WORKSPACE_LINE
    strips = [
        ((ws.center_x, ws.y_max, z), (size + w, w, w / 3)),
        ((ws.center_x, ws.y_min, z), (size + w, w, w / 3)),
        ((ws.x_min, ws.center_y, z), (w, size + w, w / 3)),
        ((ws.x_max, ws.center_y, z), (w, size + w, w / 3)),
    ]
    return [
        Part(f"workspace/edge_{i}", "box", extents, WORKSPACE_COLOR, moves=False, pose=(centre, (0, 0, 0, 1)))
        for i, (centre, extents) in enumerate(strips)
    ]


def _block_part(world: BlockWorld, index: int) -> Part:
    block = world.blocks[index]
    extents, offset = _box_shape(world.client, block.body_id)
    color = _rgb_hex(COLORS[block.color])
    return Part(f"blocks/{index}_{block.color}", "box", extents, color, body=block.body_id, offset=offset)


def _link_name(client: int, body: int, link: int) -> str:
    if link == -1:
        return p.getBodyInfo(body, physicsClientId=client)[0].decode()
    return p.getJointInfo(body, link, physicsClientId=client)[12].decode()


def _link_color(name: str) -> int:
    if "finger" in name:
        return FINGER_COLOR
    if name.endswith("link7"):
        return JOINT_COLOR
    return LINK_COLOR


def mesh_file_for(visual_file: str, collision_meshes: bool) -> str:
    """The mesh to draw: the collision mesh of the same name when asked for and present."""
    if collision_meshes:
        folder, name = os.path.split(visual_file)
        if os.path.basename(folder) == "visual":
            candidate = os.path.join(os.path.dirname(folder), "collision", name)
            if os.path.exists(candidate):
                return candidate
    return visual_file


def _robot_parts(world: BlockWorld, collision_meshes: bool) -> list[Part]:
    client, body = world.client, world.robot.body_id
    parts = []
    for shape in p.getVisualShapeData(body, physicsClientId=client):
        link, geom, dims, filename = shape[1], shape[2], shape[3], shape[4]
        if geom != GEOM_MESH:
            continue
        name = _link_name(client, body, link)
        mesh = mesh_file_for(filename.decode(), collision_meshes)
        parts.append(
            Part(
                f"robot/{name}",
                "mesh",
                tuple(float(v) for v in dims),
                _link_color(name),
                body=body,
                link=link,
                mesh_file=mesh,
                offset=(tuple(shape[5]), tuple(shape[6])),
            )
        )
    return parts


# -- poses and commands -------------------------------------------------------------
def pose_matrix(
    position: Sequence[float], quaternion: Sequence[float], scale: Sequence[float] = (1.0, 1.0, 1.0)
) -> np.ndarray:
    """4x4 homogeneous matrix of a pose, quaternion ``(x, y, z, w)``, with an optional scale."""
    x, y, z, w = (float(v) for v in quaternion)
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    rot = np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )
    out = np.eye(4)
    out[:3, :3] = rot * np.asarray(scale, dtype=float)[None, :]
    out[:3, 3] = [float(v) for v in position]
    return out


@functools.cache
def _obj_geometry_class() -> type:
    """meshcat's mesh-file geometry, lowered with the viewer's current type name.

    ``ObjMeshGeometry.from_file`` lowers to ``"_meshfile"``, which the bundled viewer
    still reads but warns about in the browser console once per mesh.
    """
    from meshcat.geometry import MeshGeometry

    class ObjFileGeometry(MeshGeometry):
        def lower(self, object_data: Any) -> dict[str, Any]:
            data = super().lower(object_data)
            data["type"] = "_meshfile_geometry"
            return data

    return ObjFileGeometry


def obj_geometry(path: str) -> Any:
    """A meshcat geometry holding the text of the OBJ file at ``path``."""
    from meshcat import geometry as g

    mesh = g.ObjMeshGeometry.from_file(path)
    return _obj_geometry_class()(mesh.contents, mesh.mesh_format)


def _geometry_and_material(part: Part) -> tuple[Any, Any]:
    from meshcat import geometry as g

    geometry = g.Box([float(v) for v in part.size]) if part.kind == "box" else obj_geometry(part.mesh_file)
    material = g.MeshPhongMaterial(color=part.color, opacity=part.opacity, reflectivity=0.3)
    return geometry, material


def setup_commands(model: SceneModel, root: Path) -> list[Any]:
    """meshcat commands that create every part below ``root`` and place the fixed ones."""
    from meshcat.commands import SetObject, SetTransform

    commands: list[Any] = []
    for part in model.parts:
        node = root.append(part.path)
        visual = node.append("visual")
        geometry, material = _geometry_and_material(part)
        commands.append(SetObject(geometry, material, visual))
        scale = part.size if part.kind == "mesh" else (1.0, 1.0, 1.0)
        if part.offset != IDENTITY_POSE or part.kind == "mesh":
            commands.append(SetTransform(pose_matrix(*part.offset, scale), visual))
        if part.pose is not None:
            commands.append(SetTransform(pose_matrix(*part.pose), node))
    return commands


def transform_command(root: Path, part: Part, pose: Sequence[float]) -> Any:
    """The command that moves ``part``'s node to ``pose`` (a row of :meth:`SceneModel.read_poses`)."""
    from meshcat.commands import SetTransform

    return SetTransform(pose_matrix(pose[:3], pose[3:7]), root.append(part.path))


CAMERA_TARGET = (0.40, 0.0, 0.15)
"""Where the default view looks: between the arm's base and the middle of the workspace."""
CAMERA_OFFSET = (0.62, -0.55, 0.42)
"""From the target to the eye, in world coordinates (in front of and to the right of the arm)."""


def view_commands(target: Sequence[float] = CAMERA_TARGET, offset: Sequence[float] = CAMERA_OFFSET) -> list[Any]:
    """Hide meshcat's grid and axes (they would flicker against the table top) and aim the camera.

    meshcat's camera sits on ``/Cameras/default/rotated``, a frame turned a quarter
    turn about x (three.js is y-up), so a world offset ``(dx, dy, dz)`` is
    ``(dx, dz, -dy)`` there; the orbit controls circle the origin of ``/Cameras/default``.
    """
    from meshcat.commands import SetProperty, SetTransform
    from meshcat.path import Path

    dx, dy, dz = (float(v) for v in offset)
    return [
        SetProperty("visible", False, Path(("Grid",))),
        SetProperty("visible", False, Path(("Axes",))),
        SetTransform(pose_matrix(target, (0, 0, 0, 1)), Path(("Cameras", "default"))),
        SetProperty("position", [dx, dz, -dy], Path(("Cameras", "default", "rotated", "<object>"))),
    ]
