"""Record an episode and replay it in 3D from one offline HTML file (paper App. B.2, Fig. 5).

A :class:`ReplayRecorder` listens to a :class:`~lgm_lite.world.BlockWorld` and,
at each motion keyframe of a grasp or place, keeps the pose of every block and
Panda link and the simulated time. :meth:`ReplayRecorder.to_html` writes a single
self-contained page: meshcat's bundled three.js viewer inlined, the scene created
with meshcat "set_object" commands (the Panda from its small collision meshes),
and a control bar to play, pause and scrub, with the action under way named
("grasp red ✓"). The page loads nothing from the network.

>>> recorder = ReplayRecorder(world).start()
>>> recorder.record_action(world.grasp(pixel, angle))
>>> recorder.stop().to_html("episode.html", title="stack red on blue")
"""

from __future__ import annotations

import html
import json
import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lgm_lite.provenance import atomic_write_text
from lgm_lite.viz._scene import SceneModel, build_scene_model, setup_commands, view_commands, world_signature
from lgm_lite.world.scene import TIME_STEP, ActionResult, BlockWorld

ROOT = ("meshcat", "lgm")
"""Scene path of everything the replay draws (the same place a :class:`MeshcatMirror` draws it)."""
DECIMALS = 5
"""Poses are stored in the page rounded to 10 micrometres (and 1e-5 in quaternion units)."""


@dataclass(frozen=True)
class Frame:
    """One recorded keyframe: simulated time (s) and a ``(parts, 7)`` array of ``(x, y, z, qx, qy, qz, qw)``."""

    time: float
    poses: np.ndarray


@dataclass(frozen=True)
class ActionMark:
    """An action noted with :meth:`ReplayRecorder.record_action`: it ended at frame ``frame``."""

    frame: int
    label: str
    result: ActionResult


def action_label(result: ActionResult) -> str:
    """A short label such as ``"grasp red ✓"`` or ``"grasp nothing ✗"``."""
    what = result.color or "nothing"
    return f"{result.kind} {what} {'✓' if result.success else '✗'}"


class ReplayRecorder:
    """Records the poses of a world's blocks and Panda links at each keyframe, for :meth:`to_html`.

    The scene (which blocks, their colours) is taken when :meth:`start` is called; if the
    world is reset while recording, later keyframes belong to another scene and are
    dropped with a warning.
    """

    def __init__(self, world: BlockWorld, collision_meshes: bool = True) -> None:
        self.world = world
        self.collision_meshes = collision_meshes
        self.model: SceneModel | None = None
        self.frames: list[Frame] = []
        self.actions: list[ActionMark] = []
        self._recording = False
        self._warned_reset = False
        self._time_offset = 0.0

    # -- recording -------------------------------------------------------------------
    def start(self) -> ReplayRecorder:
        """Begin recording: forget earlier frames, note the scene, keep the current state as frame 0."""
        if self._recording:
            return self
        self.model = build_scene_model(self.world, self.collision_meshes)
        self.frames, self.actions = [], []
        self._warned_reset = False
        self._time_offset = 0.0
        self.capture()
        self.world.add_listener(self._on_keyframe)
        self._recording = True
        return self

    def stop(self) -> ReplayRecorder:
        """Stop recording; the state at this moment becomes the last frame (if it differs)."""
        if self._recording:
            self.world.remove_listener(self._on_keyframe)
            self._recording = False
            self.capture(only_if_changed=True)
        return self

    @property
    def recording(self) -> bool:
        return self._recording

    def _on_keyframe(self, world: BlockWorld) -> None:
        self.capture()

    def capture(self, only_if_changed: bool = False) -> bool:
        """Keep the world's current state as a frame; returns whether a frame was added."""
        model = self._require_model()
        if world_signature(self.world) != model.signature:
            if not self._warned_reset:
                warnings.warn(
                    "the world was reset while recording; keyframes of the new scene are not recorded",
                    stacklevel=2,
                )
                self._warned_reset = True
            return False
        poses = model.read_poses()
        if only_if_changed and self.frames and np.array_equal(self.frames[-1].poses, poses):
            return False
        time = self.world.sim_steps * TIME_STEP + self._time_offset
        if self.frames and time < self.frames[-1].time:
            # a reset that rebuilt the same scene (e.g. BlockWorld.restore) restarts sim_steps at 0
            self._time_offset += self.frames[-1].time - time
            time = self.frames[-1].time
        self.frames.append(Frame(time, poses))
        return True

    def record_action(self, result: ActionResult, label: str | None = None) -> ActionMark:
        """Note a grasp or place that has just returned; it spans the frames since the previous one noted.

        Call it right after the action: the state at that moment is kept as a frame (if it
        changed), so the action ends on an exact frame. For actions noted afterwards, such
        as an oracle episode's, use :meth:`record_actions`.
        """
        if self._recording:
            self.capture(only_if_changed=True)
        return self._mark(len(self.frames) - 1, result, label)

    def record_actions(self, results: Sequence[ActionResult]) -> list[ActionMark]:
        """Note actions that ran back to back and have just finished (e.g. ``OracleResult.actions``).

        The last one ends now; each earlier one ends ``sim_steps`` of its successor
        before, so every action is matched to the frames it spanned.
        """
        if self._recording:
            self.capture(only_if_changed=True)
        results = list(results)
        times = self.times
        ends = [self.world.sim_steps]
        for result in reversed(results[1:]):
            ends.append(ends[-1] - result.sim_steps)
        ends.reverse()
        marks = []
        for result, end in zip(results, ends):
            frame = int(np.searchsorted(times, end * TIME_STEP + self._time_offset + 1e-9, side="right")) - 1
            marks.append(self._mark(frame, result, None))
        return marks

    def _mark(self, frame: int, result: ActionResult, label: str | None) -> ActionMark:
        if not self.frames:
            raise RuntimeError("nothing recorded yet; expected start() before the actions")
        mark = ActionMark(max(frame, 0), label or action_label(result), result)
        self.actions.append(mark)
        return mark

    def _require_model(self) -> SceneModel:
        if self.model is None:
            raise RuntimeError("nothing recorded yet; expected start() to be called first")
        return self.model

    # -- reading back ----------------------------------------------------------------
    @property
    def times(self) -> np.ndarray:
        """Simulated time of each frame, in seconds (``world.sim_steps / 240``, kept increasing across a reset)."""
        return np.array([f.time for f in self.frames])

    def part_paths(self) -> list[str]:
        """The moving parts, in the order of the rows of each frame's ``poses``."""
        return [part.path for part in self._require_model().moving]

    def block_poses(self, frame: int = -1) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(position, quaternion xyzw)`` of every block in ``frame``, in block-index order."""
        model = self._require_model()
        poses = self.frames[frame].poses
        rows = [row for row, part in enumerate(model.moving) if part.path.startswith("blocks/")]
        return [(poses[row, :3].copy(), poses[row, 3:].copy()) for row in rows]

    # -- the HTML replay -------------------------------------------------------------
    def to_html(self, path: str | os.PathLike[str], title: str = "LGM-lite replay") -> Path:
        """Write one self-contained HTML file that replays the recording in 3D; returns its path.

        The page inlines meshcat's viewer (``meshcat/viewer/dist/main.min.js``), builds
        the scene with meshcat ``set_object`` commands, and steps through the frames with
        ``requestAnimationFrame`` in simulated time; a bar below the title holds play/pause,
        a speed choice, a frame slider, the time and the action under way.
        """
        model = self._require_model()
        if not self.frames:
            raise RuntimeError("no frames recorded; expected start() before the episode")
        data = self._page_data(model, title)
        page = render_page(title, viewer_js(), to_json(data))
        return atomic_write_text(path, page)

    def _page_data(self, model: SceneModel, title: str) -> dict[str, Any]:
        from meshcat.path import Path as MeshcatPath

        root = MeshcatPath(ROOT)
        setup = [command.lower() for command in view_commands() + setup_commands(model, root)]
        times = [round(float(f.time), 4) for f in self.frames]
        poses = [np.round(f.poses, DECIMALS).ravel().tolist() for f in self.frames]
        return {
            "title": title,
            "setup": setup,
            "paths": [root.append(part.path).lower() for part in model.moving],
            "times": times,
            "poses": poses,
            "actions": [{"frame": m.frame, "label": m.label, "success": bool(m.result.success)} for m in self.actions],
        }


# -- page assembly -------------------------------------------------------------------
def viewer_js() -> str:
    """The text of meshcat's bundled browser viewer, ``meshcat/viewer/dist/main.min.js``."""
    import meshcat

    js_path = os.path.join(os.path.dirname(meshcat.__file__), "viewer", "dist", "main.min.js")
    with open(js_path, encoding="utf-8") as handle:
        js = handle.read()
    if re.search(r"</script|<!--", js, flags=re.IGNORECASE):
        raise ValueError(f"{js_path} contains '</script' or '<!--'; it cannot be inlined in a <script> element")
    return js


def to_json(data: Any) -> str:
    """JSON for embedding in a ``<script>`` element; fails on anything not JSON-serialisable.

    Every ``<`` is written as ``\\u003c`` (it can only occur inside strings, such as mesh
    text), so the data cannot close its element early.
    """

    def refuse(value: Any) -> Any:
        raise TypeError(f"cannot embed {type(value).__name__} in the replay page; expected JSON data")

    text = json.dumps(data, ensure_ascii=False, allow_nan=False, separators=(",", ":"), default=refuse)
    return text.replace("<", "\\u003c")


STYLE = """
html, body { margin: 0; height: 100%; overflow: hidden; font-family: system-ui, sans-serif; font-size: 14px; }
body { display: flex; flex-direction: column; }
#bar { display: flex; flex-wrap: wrap; align-items: center; gap: 10px; padding: 6px 10px;
       background: #222; color: #eee; }
#bar h1 { font-size: 15px; margin: 0 8px 0 0; font-weight: 600; white-space: nowrap; }
#bar button, #bar select { font-size: 14px; }
#slider { flex: 1; min-width: 120px; }
#time { font-variant-numeric: tabular-nums; min-width: 150px; white-space: nowrap; }
#action { min-width: 140px; font-weight: 600; white-space: nowrap; }
#actions { padding: 4px 10px; background: #333; color: #bbb; font-size: 13px; white-space: nowrap; overflow-x: auto; }
#actions span { margin-right: 12px; }
#actions span.now { color: #fff; text-decoration: underline; }
#actions span.fail { color: #f99; }
#view { position: relative; flex: 1; min-height: 200px; }
#meshcat-pane { position: absolute; inset: 0; overflow: hidden; }
"""

PLAYER_JS = r"""
(function () {
  const data = JSON.parse(document.getElementById("lgm-replay-data").textContent);
  const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  data.setup.forEach((cmd) => viewer.handle_command(cmd));
  const n = data.times.length, parts = data.paths.length;
  const slider = document.getElementById("slider"), play = document.getElementById("play");
  const speed = document.getElementById("speed"), timeLabel = document.getElementById("time");
  const actionLabel = document.getElementById("action"), list = document.getElementById("actions");
  slider.max = String(n - 1);
  const items = data.actions.map((a, i) => {
    const s = document.createElement("span");
    s.textContent = (i + 1) + ". " + a.label;
    if (!a.success) s.className = "fail";
    list.appendChild(s);
    return s;
  });
  function matrix(p, o) {  // column-major 4x4 from position and quaternion (x, y, z, w)
    const x = p[o + 3], y = p[o + 4], z = p[o + 5], w = p[o + 6];
    const s = 2 / (x * x + y * y + z * z + w * w);  // the stored quaternions are rounded: renormalise
    return [1 - s * (y * y + z * z), s * (x * y + z * w), s * (x * z - y * w), 0,
            s * (x * y - z * w), 1 - s * (x * x + z * z), s * (y * z + x * w), 0,
            s * (x * z + y * w), s * (y * z - x * w), 1 - s * (x * x + y * y), 0,
            p[o], p[o + 1], p[o + 2], 1];
  }
  function actionAt(f) {  // the action under way at frame f: the first that ends at or after it
    for (let i = 0; i < data.actions.length; i++) if (data.actions[i].frame >= f) return i;
    return -1;
  }
  let frame = -1, clock = 0, playing = n > 1, last = null;
  function show(f) {
    f = Math.max(0, Math.min(n - 1, f));
    if (f === frame) return;
    frame = f;
    const pose = data.poses[f];
    for (let k = 0; k < parts; k++) {
      viewer.handle_command({type: "set_transform", path: data.paths[k], matrix: matrix(pose, 7 * k)});
    }
    slider.value = String(f);
    timeLabel.textContent = "t = " + data.times[f].toFixed(2) + " s  (" + (f + 1) + "/" + n + ")";
    const a = actionAt(f);
    actionLabel.textContent = a < 0 ? (data.actions.length ? "done" : "") : data.actions[a].label;
    items.forEach((s, i) => s.classList.toggle("now", i === a));
  }
  function setPlaying(on) {
    playing = on;
    last = null;
    play.textContent = on ? "Pause" : "Play";
  }
  function tick(now) {
    if (playing) {
      if (last !== null) clock += (now - last) / 1000 * Number(speed.value);
      last = now;
      let f = Math.max(frame, 0);
      while (f + 1 < n && data.times[f + 1] <= data.times[0] + clock) f++;
      show(f);
      if (f >= n - 1) setPlaying(false);
    }
    requestAnimationFrame(tick);
  }
  play.addEventListener("click", () => {
    if (!playing && frame >= n - 1) { frame = -1; clock = 0; show(0); }
    setPlaying(!playing);
  });
  slider.addEventListener("input", () => {
    setPlaying(false);
    show(Number(slider.value));
    clock = data.times[frame] - data.times[0];
  });
  show(0);
  setPlaying(playing);
  requestAnimationFrame(tick);
  window.lgmReplay = {viewer: viewer, show: show, frames: n};
})();
"""


def render_page(title: str, js: str, data_json: str) -> str:
    """The replay page: style, control bar, the inlined viewer, the data and the player script."""
    safe_title = html.escape(title)
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            f"<title>{safe_title}</title>",
            f"<style>{STYLE}</style>",
            "</head>",
            "<body>",
            '<div id="bar">',
            f"<h1>{safe_title}</h1>",
            '<button id="play" type="button">Play</button>',
            '<select id="speed" title="playback speed">'
            '<option value="0.25">0.25x</option><option value="0.5">0.5x</option>'
            '<option value="1" selected>1x</option><option value="2">2x</option><option value="4">4x</option>'
            "</select>",
            '<input id="slider" type="range" min="0" max="0" value="0" step="1">',
            '<span id="time"></span>',
            '<span id="action"></span>',
            "</div>",
            '<div id="actions"></div>',
            '<div id="view"><div id="meshcat-pane"></div></div>',
            "<!-- meshcat viewer (MIT licence), inlined from meshcat/viewer/dist/main.min.js -->",
            f'<script id="meshcat-viewer">{js}</script>',
            f'<script id="lgm-replay-data" type="application/json">{data_json}</script>',
            f"<script>{PLAYER_JS}</script>",
            "</body>",
            "</html>",
            "",
        ]
    )


def embed_replay(path: str | os.PathLike[str], height: int = 460):
    """The replay page at ``path`` as a notebook output that keeps working after the kernel stops.

    The live meshcat view is an iframe to a server in the kernel, so it goes blank once the kernel ends;
    this puts the whole self-contained page (viewer, scene and frames) into the output itself, as the
    ``srcdoc`` of an iframe, so a saved or exported notebook still plays the episode in any browser.
    Returns an ``IPython.display.HTML``.
    """
    from IPython.display import HTML

    page = Path(path).read_text(encoding="utf-8")
    frame = (f'<iframe srcdoc="{html.escape(page, quote=True)}" style="width:100%;height:{int(height)}px;'
             'border:1px solid #ccc" title="offline 3D replay"></iframe>')  # fmt: skip
    with warnings.catch_warnings():  # IPython suggests IFrame(src=...), which needs the file beside the notebook
        warnings.simplefilter("ignore", UserWarning)
        return HTML(frame)
