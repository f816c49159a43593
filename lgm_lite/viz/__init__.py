"""Views of the simulated block world (paper App. B.2, Fig. 5: the simulation environment).

* :mod:`~lgm_lite.viz.plots`: the top-down observation (colour, heightmap, block ids) in matplotlib.
* :mod:`~lgm_lite.viz.meshcat_view`: :class:`MeshcatMirror`, a live 3D view in meshcat that follows grasp and place.
* :mod:`~lgm_lite.viz.replay`: :class:`ReplayRecorder`, which records an episode and writes a
  self-contained offline HTML page that replays it in 3D.

Importing this package starts no meshcat server and does not import meshcat.
"""

from lgm_lite.viz.meshcat_view import MeshcatMirror
from lgm_lite.viz.plots import (
    overlay_mask,
    plot_curves,
    pyplot,
    save_observation_png,
    show_observation,
    show_q_maps,
    show_top_views,
)
from lgm_lite.viz.replay import ActionMark, Frame, ReplayRecorder, action_label

__all__ = [
    "ActionMark",
    "Frame",
    "MeshcatMirror",
    "ReplayRecorder",
    "action_label",
    "overlay_mask",
    "plot_curves",
    "pyplot",
    "save_observation_png",
    "show_observation",
    "show_q_maps",
    "show_top_views",
]
