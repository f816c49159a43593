"""The language-guided agent: one command, one primitive at a time (§5.1, Fig. 1).

With nothing in the gripper the agent grasps, otherwise it places. Before a
grasp the mask source predicts both masks from the current image and the
command, as the masker was trained (its inputs are the scene before the grasp);
the place that follows uses that prediction's place mask, with the
common-sense mask and the block segments of the scene as it is after the grasp.
SPOT-Q (trained without language) supplies Q, and :func:`~lgm_lite.guide.fusion.fuse`
picks the action from Q' = M ⊙ Q. As in SPOT-Q's own test trials, a choice is
not repeated in a scene (and for a command) already seen since the last
:meth:`GuidedAgent.forget` (:mod:`lgm_lite.spotq.revisits`).

Commands may be in any words: the :class:`~lgm_lite.guide.reader.CommandReader` reads the task
(which SPOT-Q policy acts) and the two blocks, or refuses before anything moves. The masker reads
the command itself. If the gripper holds a block other than the one the command moves (a grasp
of the wrong block, or a new command), the agent says so and puts it back where it took it from
instead of carrying it out with the wrong block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lgm_lite.commands.templates import SPOTQ_TASK
from lgm_lite.guide.commands import GuideError, read_in_scene
from lgm_lite.guide.fusion import Fusion, check_rules, fuse
from lgm_lite.guide.maskers import MaskSource, PredictedMasks
from lgm_lite.spotq.revisits import RevisitMemory
from lgm_lite.spotq.segments import segment_blocks
from lgm_lite.world import tasks
from lgm_lite.world.camera import Observation
from lgm_lite.world.scene import ActionResult, BlockWorld

DEFAULT_SPOTQ = {"stacks": "spotq_stack.safetensors", "rows": "spotq_row.safetensors"}
"""The shipped SPOT-Q policies (files in ``provenance.CHECKPOINTS_DIR``), one per task."""
SHIFTED_SPOTQ = {"stacks": "spotq_stack_shifted.safetensors", "rows": "spotq_row_shifted.safetensors"}
"""The shipped policies for the shifted (simulated) camera: each simulation policy fine-tuned there for 1,500
actions (``spotq train --from ... --domain shifted``; docs/spotq.md)."""
MAX_ACTIONS_PER_COMMAND = 6
"""Ad-hoc commands: actions (grasps and places) tried for one command before moving on."""
NEXT_TO = 0.09
"""A placed block is reported "next to" the nearest other block when their centres are this close (m)."""


def shipped_spotq(task: str, domain: str = "sim") -> Path:
    """The shipped SPOT-Q checkpoint of dataset task ``task`` for the camera ``domain`` (``"sim"`` or
    ``"shifted"``): :data:`DEFAULT_SPOTQ` or :data:`SHIFTED_SPOTQ`."""
    from lgm_lite.provenance import CHECKPOINTS_DIR

    return CHECKPOINTS_DIR / (SHIFTED_SPOTQ if domain == "shifted" else DEFAULT_SPOTQ)[task]


def load_policies(paths: dict[str, str | Path] | None = None, tasks_needed: tuple[str, ...] = ("stacks", "rows"),
                  domain: str = "sim"):  # fmt: skip
    """SPOT-Q policies per dataset task (``"stacks"``, ``"rows"``): the files in ``paths``, else the shipped ones
    for ``domain`` (:func:`shipped_spotq`); a missing file raises ``CheckpointError``."""
    from lgm_lite.spotq.checkpoint import load_policy

    policies = {}
    for task in tasks_needed:
        path = Path((paths or {}).get(task) or shipped_spotq(task, domain))
        policies[task] = load_policy(path, SPOTQ_TASK[task])[0]
    return policies


@dataclass
class Step:
    """One guided action: the command, what the masks and Q said, and what the world did."""

    command: str
    task: str
    primitive: str
    observation: Observation
    """The scene the action was chosen in."""
    masks: PredictedMasks | None
    fusion: Fusion | None
    """None for a put-back, which follows no masks."""
    result: ActionResult
    placed_on: str | None = None
    """For a place: the colour of the block the placed block rests on (stacks) or stands next to (rows),
    or ``"table"``; None for a grasp."""
    extra: dict = field(default_factory=dict)
    """``understood``: the reader's line; ``put_back``: the note of a put-back (:meth:`GuidedAgent.put_back`)."""

    def summary(self) -> dict:
        """The step as plain data (for ``--json`` and the demo)."""
        return {
            "command": self.command,
            "primitive": self.primitive,
            "color": self.result.color,
            "placed_on": self.placed_on,
            "success": bool(self.result.success),
            "pixel": list(self.result.pixel),
            "angle": round(float(self.result.angle), 4),
            **{k: v for k, v in self.extra.items() if k in ("understood", "put_back")},
        }


def placed_on(world: BlockWorld, task: str, color: str) -> str:
    """The block a just-placed ``color`` block rests on (stacks) or stands next to (rows), else ``"table"``."""
    states = world.block_states()
    index = world.block(color).index
    if task == "stacks":
        for column in tasks.stacks(states):
            if index in column[1:]:
                return states[column[column.index(index) - 1]].color
        return "table"
    here = states[index].position[:2]
    near = [(math.dist(s.position[:2], here), s.color) for i, s in enumerate(states) if i != index]
    distance, name = min(near, default=(math.inf, "table"))
    return name if distance <= NEXT_TO else "table"


@dataclass
class Choice:
    """An action :meth:`GuidedAgent.choose` decided on, before the world moves (a :class:`Step` once carried out)."""

    command: str
    reading: object
    """The reader's :class:`~lgm_lite.guide.reader.Reading` of ``command``."""
    obs: Observation
    masks: PredictedMasks | None
    fusion: Fusion | None
    """None for a put-back, which follows no masks."""
    pixel: tuple[int, int]
    """The heightmap pixel (224 x 224) the arm goes to: a cell centre of SPOT-Q's 56 x 56 grid."""
    angle: float
    anchor: str | None
    """For a SPOT-Q place, what the policy puts over the pixel (``BlockWorld.place``); None for a put-back (the
    world's own anchor) and a grasp."""
    note: str = ""
    """A put-back's note."""

    @property
    def primitive(self) -> str:
        return "place" if self.fusion is None else self.fusion.primitive


class GuidedAgent:
    """SPOT-Q policies plus a mask source, acting in a :class:`BlockWorld` on template commands.

    ``masks`` is a :class:`~lgm_lite.guide.maskers.MaskSource`, or None for RL only. ``without`` names
    fusion rules of :data:`~lgm_lite.guide.fusion.RULES` to turn off (an ablation; by default all are on).
    """

    def __init__(self, world: BlockWorld, policies: dict, masks: MaskSource | None,
                 without: tuple[str, ...] | frozenset[str] = ()) -> None:  # fmt: skip
        self.world = world
        self.policies = policies
        self.masks = masks
        self.without = check_rules(without)
        self._prediction: tuple[str, PredictedMasks | None] | None = None
        self._grasped_at: tuple[tuple[int, int], float] | None = None
        """Pixel and angle of the last successful grasp (where :meth:`put_back` returns the block)."""
        self.memory = RevisitMemory()

    def forget(self) -> None:
        """Drop the stored prediction and the scenes seen (after a reset, say)."""
        self._prediction = None
        self.memory.forget()

    def predict(self, obs: Observation, command: str) -> PredictedMasks | None:
        """Both masks for ``command`` on ``obs`` (None for RL only), kept for the place that follows."""
        masks = None if self.masks is None else self.masks(obs, command)
        self._prediction = (command, masks)
        return masks

    def plan(
        self, command: str, obs: Observation | None = None, row_goal: int | None = None
    ) -> tuple[str, Observation, PredictedMasks | None, Fusion]:
        """Choose the next action for ``command`` without taking it: (task, observation, masks, fusion).

        ``row_goal`` is the length of the row being built, when known (see :func:`~lgm_lite.guide.fusion.row_room`).

        A command the reader refuses, or a colour not in the scene, raises
        :class:`~lgm_lite.guide.commands.GuideError` before anything happens.
        """
        reading = self.understand(command)
        return (reading.task, *self._plan(reading, command, obs, row_goal))

    def understand(self, command: str):
        """The reader's :class:`~lgm_lite.guide.reader.Reading` of ``command`` in this scene (a
        :class:`~lgm_lite.guide.commands.GuideError` if it cannot be carried out here). A network masker is
        handed the reader's MiniLM pass, so the command is encoded once."""
        from lgm_lite.guide.reader import default_reader

        reading = read_in_scene(command, self.world.colors)
        if reading.task not in self.policies:
            raise GuideError(f"{command!r} reads as a {reading.task} command, but no SPOT-Q {reading.task} policy "
                             f"is loaded; expected one of {', '.join(self.policies)}")
        prime = getattr(self.masks, "prime", None)
        if prime is not None and getattr(default_reader(), "last", None):
            prime(command, default_reader().last["features"].hidden)
        return reading

    def _plan(self, reading, command: str, obs: Observation | None, row_goal: int | None):
        task = reading.task
        obs = obs if obs is not None else self.world.observe()
        primitive = "place" if self.world.held is not None else "grasp"
        if primitive == "grasp" or self._prediction is None or self._prediction[0] != command:
            masks = self.predict(obs, command)
        else:
            masks = self._prediction[1]
        policy = self.policies[task]
        predicted = None if masks is None else getattr(masks, primitive)
        q = policy.q_maps(obs)
        segments = segment_blocks(obs.color, obs.depth)  # once, for the fusion and the memory
        avoid = None
        if "revisit-memory" not in self.without:
            avoid = self.memory.avoid(obs, (command, primitive), q.shape[2:], segments)
        if task != "rows" or "row-room" in self.without:
            row_goal = None
        fusion = fuse(q, obs.color, obs.depth, primitive, policy.task, predicted, policy.angles.numpy(),
                      segments=segments, row_goal=row_goal, avoid=avoid,
                      inner_face="inner-face" not in self.without)  # fmt: skip
        return obs, masks, fusion

    def step(self, command: str, row_goal: int | None = None) -> Step:
        """Take one action (a grasp, or with a block in hand a place) towards ``command``.

        Holding a block that ``command`` does not move, the agent puts it back instead (:meth:`put_back`).
        The action is :meth:`choose`'s, carried out by :meth:`carry_out`.
        """
        return self.carry_out(self.choose(command, row_goal))

    def choose(self, command: str, row_goal: int | None = None) -> Choice:
        """Decide :meth:`step`'s action without taking it, and remember it as taken (the revisit memory).

        The choice the Gymnasium environments' :class:`~lgm_lite.envs.GuidedPolicy` hands to ``env.step``; a
        command the reader refuses raises :class:`~lgm_lite.guide.commands.GuideError` before anything happens.
        """
        reading = self.understand(command)
        held = self.world.held
        if held is not None and held.color != reading.a:
            return self._put_back_choice(command, reading)
        obs, masks, fusion = self._plan(reading, command, None, row_goal)
        action = fusion.action
        self.memory.record(obs, (command, fusion.primitive), action.row, action.col)
        anchor = self.policies[reading.task].place_anchor if fusion.primitive == "place" else None
        return Choice(command, reading, obs, masks, fusion, action.pixel, action.angle, anchor)

    def grasped(self, choice: Choice, success: bool) -> None:
        """Note how a chosen grasp went: a successful one is where :meth:`put_back` returns its block."""
        if choice.fusion is not None and choice.fusion.primitive == "grasp" and success:
            self._grasped_at = (choice.pixel, choice.angle)

    def carry_out(self, choice: Choice) -> Step:
        """Carry out an action from :meth:`choose` in the world: SPOT-Q's grasp or place, or a put-back."""
        reading, command = choice.reading, choice.command
        if choice.fusion is None:
            result = self.world.place(choice.pixel, choice.angle)
            held = result.color
            return Step(command, reading.task, "place", choice.obs, None, None, result,
                        placed_on(self.world, reading.task, held),
                        {"understood": reading.describe(), "put_back": choice.note})  # fmt: skip
        result = self.policies[reading.task].act(self.world, choice.fusion.action)
        self.grasped(choice, result.success)
        primitive = choice.fusion.primitive
        on = placed_on(self.world, reading.task, result.color) if primitive == "place" else None
        return Step(command, reading.task, primitive, choice.obs, choice.masks, choice.fusion, result, on,
                    {"understood": reading.describe()})  # fmt: skip

    def put_back(self, command: str, reading) -> Step:
        """Set the held block down where it was grasped (the command moves another block); a place step."""
        return self.carry_out(self._put_back_choice(command, reading))

    def _put_back_choice(self, command: str, reading) -> Choice:
        held = self.world.held.color
        obs = self.world.observe()
        pixel, angle = self._grasped_at or (self.world.block_pixel(held), 0.0)
        note = f"holding the {held} block, but {command!r} moves the {reading.a} block: put the {held} block back"
        self._prediction = None
        return Choice(command, reading, obs, None, None, pixel, angle, None, note)


def scene_colors_for(commands: list[str], num_blocks: int, seed: int) -> list[str]:
    """A scene for ad-hoc commands: the colours they name, then seeded others up to ``num_blocks``."""
    from lgm_lite.guide.commands import parse_guide_command
    from lgm_lite.world.colors import COLOR_NAMES

    named: list[str] = []
    for command in commands:
        for name in parse_guide_command(command)[1:]:
            if name not in named:
                named.append(name)
    rng = np.random.default_rng([int(seed), 5])
    others = [c for c in rng.permutation(COLOR_NAMES).tolist() if c not in named]
    return (named + others)[: max(num_blocks, len(named))]


def run_commands(agent, commands: list[str], max_actions: int = MAX_ACTIONS_PER_COMMAND, on_step=None) -> list[dict]:
    """Carry out each command in order: grasp and place until it is done or ``max_actions`` are used."""
    report = []
    for command in commands:
        reading = agent.understand(command)
        task, a, b = reading.task, reading.a, reading.b
        steps, done = [], False
        while len(steps) < max_actions and not done:
            step = agent.step(command)
            steps.append(step.summary())
            if on_step is not None:
                on_step(step)
            done = step.primitive == "place" and step.result.color == a and step.placed_on == b
        report.append({"command": command, "understood": {"task": task, "a": a, "b": b}, "done": done,
                       "actions": steps})  # fmt: skip
    return report
