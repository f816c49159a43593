"""A command panel for guided manipulation (§5.1): type or pick a command, then Step, Run or Reset.

The text box takes a command in any words ("put the red one on top of the blue block"); as it is
typed, the panel shows what the reader understood (task, block to move, target) or why it cannot
carry it out, before anything moves.

:class:`GuidePanel` holds the widgets (a text box for a free command, two
colour dropdowns and a verb that build ``stack the X block on the Y block`` or
``move the X block next to the Y block``, the Step, Run and Reset buttons, a
status line and an Output with each step's masks) and, optionally, a
:class:`~lgm_lite.viz.MeshcatMirror` that follows the arm. Every button calls a
plain method (:meth:`GuidePanel.step`, :meth:`GuidePanel.run`,
:meth:`GuidePanel.reset`), so tests drive the panel without a browser.

In the page, each part carries a CSS class of :data:`CSS_CLASSES` (``lgm-panel`` for the whole panel,
``lgm-command`` for the text box, ``lgm-run`` for the Run button, ``lgm-status`` for the status line, ...),
so that a browser test (``tests/test_browser_panel.py``) or a stylesheet can find them.
"""

from __future__ import annotations

from collections.abc import Callable

from lgm_lite.commands.templates import TEMPLATES
from lgm_lite.guide.agent import GuidedAgent, Step
from lgm_lite.guide.commands import GuideError, read_in_scene
from lgm_lite.guide.trials import TASK_BLOCKS

VERBS = {"stack": "stacks", "move": "rows"}
RUN_LIMIT = 6
"""Run: at most this many actions for one command (it stops once the command is done)."""
CSS_CLASSES = {
    "panel": "lgm-panel", "text": "lgm-command", "understood": "lgm-understood", "step_button": "lgm-step",
    "run_button": "lgm-run", "reset_button": "lgm-reset", "status": "lgm-status", "masks_out": "lgm-masks",
    "scene_out": "lgm-scene",
}  # fmt: skip
"""The CSS class of each part of the panel in the page, by the :class:`GuidePanel` attribute that holds it."""


class GuidePanel:
    """The widgets and their callbacks around a :class:`GuidedAgent` (its world is reset by :meth:`reset`)."""

    def __init__(
        self,
        agent: GuidedAgent,
        task: str = "stacks",
        seed: int = 0,
        mirror=None,
        show_masks: bool = True,
        on_step: Callable[[Step], None] | None = None,
    ) -> None:
        import ipywidgets as w

        self.agent = agent
        agent.forget()  # no scenes remembered from an earlier run (spotq.revisits)
        self.seed = seed
        self.mirror = mirror
        self.show_masks = show_masks
        self.on_step = on_step
        self.history: list[Step] = []
        self.message = ""
        self.figure = None
        """The last step's mask figure (mask, common-sense mask, M, Q, Q'), also drawn in :attr:`masks_out`."""
        self.verb = w.ToggleButtons(options=list(VERBS), value="stack" if task == "stacks" else "move",
                                    description="verb")  # fmt: skip
        self.first = w.Dropdown(description="move")
        self.second = w.Dropdown(description="onto / by")
        self.text = w.Text(placeholder="or type a command in your words, e.g. put the red one on top of the blue block",
                           layout=w.Layout(width="32em"))  # fmt: skip
        self.step_button = w.Button(description="Step", tooltip="one grasp or place")
        self.run_button = w.Button(description="Run", tooltip="grasp and place until the command is done")
        self.reset_button = w.Button(description="Reset", tooltip="a new seeded scene")
        self.status = w.HTML()
        self.understood = w.HTML()
        """What the reader made of the command (or why it refuses it), shown before anything moves."""
        self.masks_out = w.Output()
        self.scene_out = w.Output()
        self.step_button.on_click(self.step)
        self.run_button.on_click(self.run)
        self.reset_button.on_click(self.reset)
        self.text.observe(lambda _change: self.preview(), names="value")
        for attribute, css in CSS_CLASSES.items():
            if attribute != "panel":
                getattr(self, attribute).add_class(css)
        self._refresh_colors()
        self._say(f"scene seed {seed}: {', '.join(self.agent.world.colors)}")

    # -- the command ------------------------------------------------------------------------
    def _refresh_colors(self) -> None:
        colors = list(self.agent.world.colors)
        self.first.options, self.second.options = colors, colors
        self.first.value, self.second.value = colors[0], colors[1 % len(colors)]

    def command(self) -> str:
        """The free command if one is typed, else the one the verb and dropdowns build."""
        typed = self.text.value.strip()
        if typed:
            return typed
        task = VERBS[self.verb.value]
        return TEMPLATES[task].format(a=self.first.value, b=self.second.value)

    def preview(self) -> str:
        """Read the current command without acting; shows and returns the line (an understanding or a refusal)."""
        try:
            line = f"understood: {read_in_scene(self.command(), self.agent.world.colors).describe()}"
        except GuideError as exc:
            line = f"cannot carry out: {exc}"
        self.understood.value = f"<code>{line}</code>"
        return line

    def _say(self, text: str) -> None:
        self.message = text
        self.status.value = f"<code>{text}</code>"

    # -- callbacks ----------------------------------------------------------------------------
    def _caught_up(self) -> bool:
        """Whether the dropdowns still show the world's blocks. A world reset behind the panel's back (a notebook
        cell that reuses its world) makes them stale: then they are refreshed, the status line says so, and the
        click that found it does nothing, so that no command is built from blocks the person did not pick."""
        colors = list(self.agent.world.colors)
        if list(self.first.options) == colors:
            return True
        self._take_scene(f"the scene changed outside the panel (seed {self.agent.world.spec.seed}): "
                         f"{', '.join(colors)}; pick the blocks and press again")  # fmt: skip
        return False

    def _take_scene(self, message: str) -> None:
        """Start afresh on the world's current scene: its blocks in the dropdowns, no memory of the last one."""
        self.agent.forget()
        self.history.clear()
        self._refresh_colors()
        self._say(message)

    def step(self, _button=None) -> Step | None:
        """One grasp or place for the current command; a bad command only sets the status line."""
        if not self._caught_up():
            return None
        command = self.command()
        try:
            self.preview()
            step = self.agent.step(command)
        except GuideError as exc:
            self._say(f"error: {exc}")
            return None
        self.history.append(step)
        s = step.summary()
        where = f" on {s['placed_on']}" if step.primitive == "place" else ""
        note = f" ({s['put_back']})" if "put_back" in s else ""
        self._say(f"{command}: {step.primitive} {s['color'] or 'nothing'}{where}, "
                  f"{'ok' if s['success'] else 'failed'}{note}")  # fmt: skip
        self._show(step)
        if self.on_step is not None:
            self.on_step(step)
        return step

    def run(self, _button=None) -> list[Step]:
        """Steps until the command is done (its block placed on / next to the named one) or :data:`RUN_LIMIT`."""
        steps: list[Step] = []
        while len(steps) < RUN_LIMIT:
            step = self.step()
            if step is None:
                break
            steps.append(step)
            reading = read_in_scene(step.command, self.agent.world.colors)
            a, b = reading.a, reading.b
            if step.primitive == "place" and step.result.color == a and step.placed_on == b:
                break
        return steps

    def reset(self, _button=None) -> None:
        """A new seeded scene (the next seed), with the task's block count for the current verb."""
        self.seed += 1
        self.agent.world.reset(self.seed, TASK_BLOCKS[VERBS[self.verb.value]])
        if self.mirror is not None:
            self.mirror.update()
        self.masks_out.clear_output()
        self._take_scene(f"scene seed {self.seed}: {', '.join(self.agent.world.colors)}")

    # -- showing ------------------------------------------------------------------------------
    def _show(self, step: Step) -> None:
        if not self.show_masks or step.fusion is None:
            return
        from lgm_lite.guide.plots import fusion_figure
        from lgm_lite.viz import pyplot

        self.masks_out.clear_output(wait=True)
        with self.masks_out:
            self.figure = fusion_figure(step.observation.color, step.fusion, title=f"{step.command}: {step.primitive}")
            pyplot().show()
            pyplot().close(self.figure)

    def widget(self):
        """The panel as one ipywidgets box (with the meshcat view when there is a mirror)."""
        import ipywidgets as w
        from IPython.display import display

        if self.mirror is not None:
            with self.scene_out:
                display(self.mirror.jupyter_cell(height=360))
        controls = w.VBox([
            w.HBox([self.verb]),
            w.HBox([self.first, self.second]),
            self.text,
            self.understood,
            w.HBox([self.step_button, self.run_button, self.reset_button]),
            self.status,
        ])  # fmt: skip
        panel = w.VBox([w.HBox([controls, self.scene_out]), self.masks_out])
        panel.add_class(CSS_CLASSES["panel"])
        return panel
