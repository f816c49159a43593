"""What the block world's camera sees (paper §B.2): the top-down image, heightmap and block ids.

:class:`ObservationMixin` is the part of :class:`~lgm_lite.world.scene.BlockWorld`
that renders the scene from above (224 x 224 pixels, 2 mm each; the camera is
:class:`~lgm_lite.world.camera.TopDownCamera`) and maps a block to its heightmap pixel.
"""

from __future__ import annotations

from lgm_lite.world.camera import Observation, TopDownCamera
from lgm_lite.world.domain import ShiftedDomain
from lgm_lite.world.geometry import Workspace


class ObservationMixin:
    """:class:`~lgm_lite.world.scene.BlockWorld`'s observation: the rendered views and a block's pixel.

    It uses the ``camera``, ``workspace`` and ``_body_to_block`` of the scene that
    :class:`~lgm_lite.world.building.BuildingMixin` builds, and
    :class:`~lgm_lite.world.state.StateMixin`'s ``block`` and ``block_states``.
    """

    camera: TopDownCamera
    workspace: Workspace
    domain: ShiftedDomain | None
    _body_to_block: dict[int, int]

    def observe(self) -> Observation:
        """Render the top-down colour image, heightmap and block-id map (224 x 224, 2 mm/pixel), through the
        world's observation domain when it has one (:mod:`lgm_lite.world.domain`: the shifted camera)."""
        obs = self.camera.render(self._body_to_block)
        if self.domain is not None:
            obs = self.domain.apply(obs, self._shift, self._frames, self.spec.seed)
            obs = self.domain.calibrated(obs, self.workspace)
            self._frames += 1
        return obs

    def block_pixel(self, color: str) -> tuple[int, int]:
        """The heightmap pixel under the centre of the block of ``color``."""
        x, y, _ = self.block_states()[self.block(color).index].position
        return self.workspace.world_to_pixel(x, y)
