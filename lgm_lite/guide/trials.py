"""Language-guided trials and the metrics of Table 2 (§5.1, App. B.2-B.3).

* **Stacks**: 8 blocks; the goal is a random order of 4 of their colours, bottom
  to top. The commands come one at a time, ``stack the {goal[i]} block on the
  {goal[i-1]} block``, the next one once the stack holds ``goal[:i+1]``.
* **Rows**: 4 blocks; the goal orders all four, and the commands are ``move the
  {goal[i]} block next to the {goal[i-1]} block``. A row has no front: seen
  from the other side of the table ``goal`` reads backwards, and the commands
  only say which blocks are neighbours, so a row counts when it reads ``goal``
  in either direction (as the world's oracle counts it). The next command comes
  once some row holds ``goal[:i+1]`` contiguously; if a row is broken, the
  command for the first missing neighbour comes again.
* **Ending a trial**: success when the whole goal stands in order; otherwise at
  30 actions (Good Robot's limit), or early when the goal has become unreachable
  (App. B.2): a wrong block placed on the partial stack or on a goal block still
  to be moved (neither network was trained to unstack), the goal's base moved
  onto another block, the partial stack toppled, or taken apart by the agent.
  As in App. B.2, rows end early on none of these. Both tasks also end once a
  goal block has left the camera's view (it can never be grasped again; the
  paper's B.3 notes that most of its timeouts were such blocks).
* **Metrics** (Table 2): task success, the share of trials built in order;
  colour success, the share of successful grasps that picked the commanded
  colour; mean actions over the successful trials; and the causes of failure (B.3).

Trial ``i`` of a run with seed ``S`` uses scene seed ``S + i`` and draws its
goal from that seed alone, so the same seed gives the same trials for every model.

**Language** (lgm_lite's addition): with ``language`` other than ``template`` each
command is drawn from that split of :mod:`~lgm_lite.commands.paraphrase`, seeded by
the scene seed, the goal step and the attempt, so the same seed gives the same words
for every model. A command the agent refuses moves nothing; like a person, the trial
then says it again in other words (the next draw). Each refusal uses one of the 30
turns, and ``refused`` is the share of the commands given that were refused.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm import tqdm

from lgm_lite.guide.agent import GuidedAgent, Step
from lgm_lite.guide.commands import goal_commands
from lgm_lite.world import tasks
from lgm_lite.world.geometry import BLOCK_SIZE
from lgm_lite.world.scene import ActionResult, BlockState, BlockWorld

TASK_BLOCKS = {"stacks": 8, "rows": 4}
"""§5.1: "Stacking tasks use 8 colors and row-making tasks use 4"."""
GOAL_LENGTH = 4
BASE_LIFT = 0.5
"""The goal's base counts as moved onto another block when its centre is this many blocks above where it stood."""
MAX_ACTIONS = 30
"""Good Robot's limit for a failed trial."""
FAILURE_CAUSES = ("timeout", "toppled", "wrong_block", "unstacked", "base_moved", "out_of_view")
"""Why a trial failed. B.3 groups them as timeouts, toppled stacks and incorrect orderings (see :data:`B3_GROUPS`)."""
B3_GROUPS = {
    "timeout after 30 actions": ("timeout", "out_of_view"),
    "toppled stack": ("toppled",),
    "incorrect block ordering": ("wrong_block", "unstacked", "base_moved"),
}
"""App. B.3's three kinds of failure. A block out of view is listed under timeouts: that is where B.3 found them."""


def trial_goal(world: BlockWorld, task: str, scene_seed: int) -> list[str]:
    """The goal order for a trial: a seeded random order of :data:`GOAL_LENGTH` of the scene's colours."""
    rng = np.random.default_rng([int(scene_seed), 2021])
    return [str(c) for c in rng.permutation(world.colors)[:GOAL_LENGTH]]


# -- where a trial stands ------------------------------------------------------------------------------
@dataclass
class Standing:
    """How much of the goal is built, and why it can no longer be (None while it still can)."""

    built: int
    failure: str | None = None


def stack_standing(states: Sequence[BlockState], goal: Sequence[str], held: str | None = None) -> Standing:
    """How much of the goal stack stands (``goal[:built]`` bottom up), and whether it is still reachable.

    Unreachable: a block that is not next in the goal rests on the partial
    stack, or anything rests on a goal block still to be moved
    (``wrong_block``); the goal's base is neither standing on the table nor in
    the gripper: ``base_moved`` when it sits on another block, ``toppled`` when
    it lies tilted.
    """
    names = [s.color for s in states]
    columns = tasks.stacks(states)
    base = next((col for col in columns if names[col[0]] == goal[0]), None)
    if base is None:
        if held == goal[0]:
            return Standing(0)
        lifted = states[names.index(goal[0])].position[2] > BLOCK_SIZE * (0.5 + BASE_LIFT)
        return Standing(0, "base_moved" if lifted else "toppled")
    colours = [names[i] for i in base]
    built = 0
    while built < min(len(colours), len(goal)) and colours[built] == goal[built]:
        built += 1
    if len(colours) > built:
        return Standing(built, "wrong_block")
    still_to_move = set(goal[built:])
    if any(names[i] in still_to_move for col in columns for i in col[:-1]):
        return Standing(built, "wrong_block")
    return Standing(built)


def row_built(states: Sequence[BlockState], goal: Sequence[str]) -> int:
    """The largest ``k`` such that some row holds ``goal[:k]`` next to each other, read either way."""
    names = [s.color for s in states]
    best = 0
    for row in tasks.rows(states):
        colours = [names[i] for i in row]
        for reading in (colours, colours[::-1]):
            for start in range(len(reading)):
                k = 0
                while k < len(goal) and start + k < len(reading) and reading[start + k] == goal[k]:
                    k += 1
                best = max(best, k)
    return best


def row_success(states: Sequence[BlockState], goal: Sequence[str]) -> bool:
    """The longest row is exactly ``goal``, read either way."""
    return tasks.row_colors(states) in (list(goal), list(goal)[::-1])


def out_of_view(world: BlockWorld, goal: Sequence[str]) -> bool:
    """Whether some goal block (not the one in the gripper) has left the camera's view, or the table."""
    states = world.block_states()
    held = world.held.color if world.held is not None else None
    for name in goal:
        s = states[world.block(name).index]
        if name != held and (not world.workspace.contains(*s.position[:2]) or s.position[2] < 0):
            return True
    return False


# -- one trial ---------------------------------------------------------------------------------------------
@dataclass
class TrialResult:
    """One guided trial."""

    seed: int
    task: str
    goal: list[str]
    success: bool
    actions: int
    failure: str | None
    grasps: int = 0
    """Successful grasps."""
    correct_grasps: int = 0
    """Successful grasps that picked the commanded colour."""
    final: list[str] = field(default_factory=list)
    """The tallest stack (bottom up) or the longest row at the end."""
    commands: int = 0
    """Commands given (one per turn)."""
    refused: int = 0
    """Commands the agent refused (nothing moved)."""


def stack_reversal(level: int, standing: Standing, step: Step, lifting: bool, goal: Sequence[str]) -> str | None:
    """Why the built stack fell below ``level`` after ``step``, or None if it may still be recovered.

    The agent lifting the stack's top block (a wrong grasp) may put it straight
    back; if the place that follows does not, the agent has ``unstacked`` it.
    Any other drop is a ``toppled`` stack.
    """
    if standing.built >= level:
        return None
    if step.primitive == "grasp" and step.result.success and step.result.color == goal[level - 1]:
        return None if standing.built == level - 1 else "toppled"
    if lifting and step.primitive == "place" and standing.built == level - 1:
        return "unstacked"
    return "toppled"


@dataclass
class Turn:
    """What :func:`stack_reversal` reads of one action: its primitive and the world's result."""

    primitive: str
    result: ActionResult


@dataclass
class TrialTracker:
    """Where one guided trial stands, turn by turn, and when it ends (§5.1, App. B.2; the module notes).

    The rules of :func:`run_guided_trial`, kept here so that the Gymnasium environments
    (:mod:`lgm_lite.envs`) end their episodes by the same ones: each turn :meth:`give` says the command,
    then :meth:`record` (an action taken), :meth:`refuse` (the command refused) or :meth:`idle` (an action that
    moved nothing); :meth:`going_on` says whether another turn comes, and :meth:`result` how it ended.
    """

    task: str
    seed: int
    goal: list[str]
    language: str = "template"
    max_actions: int = MAX_ACTIONS
    level: int = 1
    """The goal step under way: ``goal[level]`` is the block to move next."""
    actions: int = 0
    grasps: int = 0
    correct: int = 0
    failure: str | None = None
    given: int = 0
    refused: int = 0
    lifting: bool = False
    templates: list[str] = field(init=False)

    def __post_init__(self) -> None:
        self.templates = goal_commands(self.task, self.goal)

    def going_on(self, world: BlockWorld) -> bool:
        """Whether another turn comes: no failure, under :attr:`max_actions`, the goal not built, and no goal block
        out of view (App. B.2; the last sets :attr:`failure` to ``out_of_view``)."""
        if self.failure is not None or self.actions >= self.max_actions or self.level >= len(self.goal):
            return False
        if out_of_view(world, self.goal):
            self.failure = "out_of_view"
            return False
        return True

    def command(self) -> str:
        """The command of this turn (:func:`trial_command`)."""
        return trial_command(self.task, self.goal, self.level, self.language, self.seed, self.given, self.templates)

    def give(self) -> str:
        """Say this turn's command (it counts as given)."""
        command = self.command()
        self.given += 1
        return command

    def refuse(self) -> None:
        """The agent refused the command: nothing moved, and the turn counts as an action."""
        self.refused += 1
        self.actions += 1

    def idle(self) -> None:
        """An action that moved nothing (a grasp with a block in hand, say): the turn counts."""
        self.actions += 1

    def record(self, world: BlockWorld, turn: Turn) -> None:
        """An action taken: count it and its grasp, and read how much of the goal stands (stacks: whether it
        still can, App. B.2)."""
        self.actions += 1
        goal = self.goal
        if turn.primitive == "grasp" and turn.result.success:
            self.grasps += 1
            self.correct += turn.result.color == goal[self.level]
        states = world.block_states()
        if self.task == "rows":
            self.level = max(row_built(states, goal), 1)
            return
        held = world.held.color if world.held is not None else None
        standing = stack_standing(states, goal, held)
        self.failure = standing.failure or stack_reversal(self.level, standing, turn, self.lifting, goal)
        if self.failure is not None:
            return
        self.lifting = standing.built < self.level
        self.level = max(self.level, standing.built)

    def result(self, world: BlockWorld) -> TrialResult:
        """The trial as it ended: success (stacks: the goal built with no failure; rows: :func:`row_success`), or
        why not (``timeout`` when no rule ended it)."""
        states = world.block_states()
        if self.task == "stacks":
            final = tasks.stack_colors(states)
            success = self.failure is None and self.level >= len(self.goal)
        else:
            final = tasks.row_colors(states)
            success = row_success(states, self.goal)
        failure = "timeout" if not success and self.failure is None else self.failure
        return TrialResult(self.seed, self.task, list(self.goal), success, self.actions, failure, self.grasps,
                           self.correct, final, self.given, self.refused)  # fmt: skip


def run_guided_trial(
    agent: GuidedAgent,
    task: str,
    seed: int,
    goal: Sequence[str] | None = None,
    max_actions: int = MAX_ACTIONS,
    on_step: Callable[[Step], None] | None = None,
    reset: bool = True,
    language: str = "template",
) -> TrialResult:
    """One language-guided trial in the scene of ``seed`` (fresh unless ``reset`` is False), its commands in
    ``language`` (module notes), ended by the rules of :class:`TrialTracker`."""
    from lgm_lite.guide.commands import GuideError

    world = agent.world
    if reset:
        world.reset(seed, TASK_BLOCKS[task])
    agent.forget()
    goal = list(goal or trial_goal(world, task, seed))
    trial = TrialTracker(task, seed, goal, language, max_actions)
    while trial.going_on(world):
        command = trial.give()
        try:
            step = agent.step(command, row_goal=len(goal) if task == "rows" else None)
        except GuideError:
            trial.refuse()
            continue
        if on_step is not None:
            on_step(step)
        trial.record(world, Turn(step.primitive, step.result))
    return trial.result(world)


def trial_command(task: str, goal: Sequence[str], level: int, language: str, seed: int, turn: int,
                  templates: Sequence[str]) -> str:  # fmt: skip
    """The command for goal step ``level`` at ``turn``: the template, or a paraphrase seeded by (seed, level, turn)."""
    if language == "template":
        return templates[level - 1]
    from lgm_lite.commands.paraphrase import paraphrase

    return paraphrase(task, goal[level], goal[level - 1], language, (seed, level, turn))


# -- many trials: Table 2 ---------------------------------------------------------------------------------
def summarize(results: Sequence[TrialResult]) -> dict:
    """Table 2's figures for a set of trials, plus the failure causes of App. B.3."""
    n = len(results)
    wins = [r for r in results if r.success]
    grasps = sum(r.grasps for r in results)
    correct = sum(r.correct_grasps for r in results)
    causes = Counter(r.failure for r in results if not r.success)
    failures = max(n - len(wins), 1)
    groups = {name: sum(causes[c] for c in members) for name, members in B3_GROUPS.items()}
    return {
        "trials": n,
        "task_success": len(wins) / n if n else 0.0,
        "color_success": correct / grasps if grasps else 0.0,
        "mean_actions": float(np.mean([r.actions for r in wins])) if wins else None,
        "failure_causes": {c: int(causes[c]) for c in FAILURE_CAUSES},
        "failure_groups_b3": {k: round(v / failures, 4) for k, v in groups.items()},
        "successful_grasps": grasps,
        "correct_color_grasps": correct,
        "actions": sum(r.actions for r in results),
        "commands": sum(r.commands for r in results),
        "refused": sum(r.refused for r in results) / max(sum(r.commands for r in results), 1),
    }


def evaluate_guided(
    agent: GuidedAgent,
    task: str,
    trials: int = 100,
    seed: int = 0,
    max_actions: int = MAX_ACTIONS,
    progress: bool = True,
    label: str = "",
    language: str = "template",
) -> dict:
    """Run ``trials`` guided trials on scene seeds ``seed, seed + 1, ...``: :func:`summarize` plus each trial."""
    results: list[TrialResult] = []
    start = time.perf_counter()
    bar = tqdm(range(trials), desc=f"guide {task} {label}".strip(), unit="trial", disable=not progress,
               file=sys.stderr)  # fmt: skip
    for i in bar:
        results.append(run_guided_trial(agent, task, seed + i, max_actions=max_actions, language=language))
        bar.set_postfix(success=f"{sum(r.success for r in results)}/{len(results)}")
    return trials_metrics(results, task, seed, max_actions, language, time.perf_counter() - start)


def trials_metrics(results: Sequence[TrialResult], task: str, seed: int, max_actions: int, language: str,
                   wall: float) -> dict:  # fmt: skip
    """A run of trials as its results file holds it: :func:`summarize`, the run's settings, the time per action
    and each trial, in seed order (the same whichever process or machine ran each trial)."""
    metrics = summarize(results)
    metrics.update(task=task, seed=seed, max_actions=max_actions, blocks=TASK_BLOCKS[task], language=language,
                   seconds_per_action=round(wall / max(metrics["actions"], 1), 4),
                   per_trial=[asdict(r) for r in results])  # fmt: skip
    return metrics


def is_nan(value: float | None) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))
