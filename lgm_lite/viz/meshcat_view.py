"""A live 3D mirror of the block world in meshcat (paper App. B.2, Fig. 5: the simulation environment).

PyBullet runs headless (DIRECT mode), so this is how to watch it: a
:class:`MeshcatMirror` draws the table, the outline of the 0.448 m workspace,
every block in its colour and the Panda arm, and, after :meth:`MeshcatMirror.attach`,
follows each grasp and place at the world's motion keyframes.

>>> mirror = MeshcatMirror(world)     # starts a local meshcat-server subprocess
>>> mirror.attach()                   # follow grasp/place live
>>> mirror.jupyter_cell()             # show it in a notebook (or open mirror.url())
>>> mirror.close()

meshcat is imported only when a mirror is made, so importing :mod:`lgm_lite.viz`
starts no server.
"""

from __future__ import annotations

import subprocess
from typing import Any

import numpy as np

from lgm_lite.viz._scene import (
    SceneModel,
    build_scene_model,
    setup_commands,
    transform_command,
    view_commands,
    world_signature,
)
from lgm_lite.world.scene import BlockWorld

ROOT = "lgm"
"""The mirror draws everything below ``<visualizer path>/lgm``."""
POSE_TOLERANCE = 1e-6
"""A part whose pose moved less than this (m, or quaternion units) since the last update is not re-sent."""


class MeshcatMirror:
    """Draws a :class:`~lgm_lite.world.BlockWorld` in meshcat and keeps the drawing in step with PyBullet.

    ``vis`` is an existing ``meshcat.Visualizer``; without one, a new visualizer is
    made, which connects to ``zmq_url`` if given and otherwise starts its own local
    meshcat-server subprocess (no network needed), stopped again by :meth:`close`.
    The Panda is drawn with its small collision meshes unless ``collision_meshes=False``.
    """

    def __init__(
        self,
        world: BlockWorld,
        vis: Any | None = None,
        zmq_url: str | None = None,
        collision_meshes: bool = True,
    ) -> None:
        self.world = world
        self.collision_meshes = collision_meshes
        self._owns_server = vis is None and zmq_url is None
        if vis is None:
            import meshcat

            vis = meshcat.Visualizer(zmq_url=zmq_url)
        self.vis = vis
        self._root = vis.path.append(ROOT)
        self._attached = False
        self._closed = False
        self._last: np.ndarray | None = None
        self.model: SceneModel = build_scene_model(world, collision_meshes)
        self.rebuilds = 0
        """How many times the drawing was rebuilt because the world was reset."""
        self._send_all(view_commands())
        self._draw()

    # -- drawing ------------------------------------------------------------------
    def _send_all(self, commands: list[Any]) -> None:
        for command in commands:
            self.vis.window.send(command)

    def _draw(self) -> None:
        """(Re)create every object of the current scene and put it where PyBullet has it."""
        from meshcat.commands import Delete

        self.vis.window.send(Delete(self._root))
        self._send_all(setup_commands(self.model, self._root))
        self._last = None
        self.update()

    def _rebuild_if_reset(self) -> None:
        if world_signature(self.world) != self.model.signature:
            self.model = build_scene_model(self.world, self.collision_meshes)
            self.rebuilds += 1
            self._draw()

    def update(self, world: BlockWorld | None = None) -> int:
        """Move every block and Panda link to its current PyBullet pose; returns the parts re-sent.

        Only parts that moved since the last update are sent. A world that was
        :meth:`~lgm_lite.world.BlockWorld.reset` (new body ids or colours) is redrawn
        from scratch first. ``world`` is there so that this method can be a world listener;
        it must be the mirrored world.
        """
        if self._closed:
            return 0
        if world is not None and world is not self.world:
            raise ValueError("update() was given a different world; expected the one this mirror draws")
        self._rebuild_if_reset()
        poses = self.model.read_poses()
        last = self._last
        sent = 0
        for row, part in enumerate(self.model.moving):
            if last is not None and np.allclose(poses[row], last[row], rtol=0.0, atol=POSE_TOLERANCE):
                continue
            self.vis.window.send(transform_command(self._root, part, poses[row]))
            sent += 1
        self._last = poses
        return sent

    # -- following the world --------------------------------------------------------
    def attach(self) -> MeshcatMirror:
        """Follow the world live: :meth:`update` runs at every motion keyframe of grasp and place."""
        if not self._attached and not self._closed:
            self.world.add_listener(self.update)
            self._attached = True
        return self

    def detach(self) -> MeshcatMirror:
        """Stop following the world (the drawing stays as it is)."""
        if self._attached:
            self.world.remove_listener(self.update)
            self._attached = False
        return self

    @property
    def attached(self) -> bool:
        return self._attached

    # -- showing it -------------------------------------------------------------------
    def url(self) -> str:
        """Address of the meshcat page (served by the local meshcat-server)."""
        return self.vis.url()

    def jupyter_cell(self, height: int = 480) -> Any:
        """An IPython HTML object embedding the live viewer in a notebook cell (meshcat's ``jupyter_cell``)."""
        return self.vis.jupyter_cell(height=height)

    def close(self) -> None:
        """Detach, and stop the meshcat-server subprocess if this mirror started it."""
        if self._closed:
            return
        self.detach()
        self._closed = True
        if self._owns_server:
            _stop_window(self.vis.window)

    def __enter__(self) -> MeshcatMirror:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else ("attached" if self._attached else "detached")
        return f"MeshcatMirror({len(self.world.blocks)} blocks, {state})"


def _stop_window(window: Any) -> None:
    """Close the ZMQ socket and end the server subprocess of a meshcat ``ViewerWindow``."""
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is None:
        return
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
