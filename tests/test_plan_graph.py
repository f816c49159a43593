"""The reproduction as a graph (lgm_lite/plan_graph.py, issue 29): every step's needs come before it, the critical
path and the schedule on N machines honour them, and bad input is one line."""

from __future__ import annotations

import pytest

from lgm_lite.plan_graph import critical_path, makespan, needs_within, plan_times, schedule
from lgm_lite.reproduce import LEVELS, ReproduceError, Step, plan, select


def step(name: str, minutes: float, *needs: str) -> Step:
    return Step("world", name, ("world", "--help"), minutes, needs)


@pytest.mark.parametrize("level", LEVELS)
def test_every_need_of_the_plan_is_an_earlier_step_and_tables_come_last(level, tmp_path):
    steps = plan(level, tmp_path)
    graph = needs_within(steps)
    assert all(len(needs) == len(s.needs) for s, needs in zip(steps, graph.values())), "a need names no step"
    assert set(graph["tables"]) == {s.name for s in steps[:-1]}
    by_name = {s.name: s for s in steps}
    for s in steps:  # what each stage reads, from the stages before it
        stages = {by_name[n].stage for n in s.needs}
        allowed = {"world": set(), "spotq": {"spotq"}, "commands": {"spotq"}, "bisk": set(),
                   "masker": {"commands", "masker"}, "language": {"commands", "language"},
                   "guide": {"spotq", "language"}}.get(s.stage)  # fmt: skip
        assert allowed is None or stages <= allowed, (s.name, stages)
    assert {by_name[n].stage for n in graph[next(s.name for s in steps if s.stage == "guide")]} == {"spotq",
                                                                                                    "language"}


def test_the_critical_path_and_the_schedule_of_a_small_graph():
    steps = [step("a", 10), step("c", 12), step("b", 5, "a"), step("d", 1, "b", "c")]
    assert critical_path(steps) == (16.0, ["a", "b", "d"])
    assert makespan(schedule(steps, 1)) == 28
    two = schedule(steps, 2)
    assert makespan(two) == 16 and two["b"].start == 10 and two["d"].start == 15
    assert two["a"].machine != two["c"].machine


def test_the_full_plan_on_eight_machines_honours_every_need(tmp_path):
    steps = plan("full", tmp_path)
    slots = schedule(steps, 8)
    graph = needs_within(steps)
    for name, slot in slots.items():
        assert all(slots[n].end <= slot.start + 1e-9 for n in graph[name]), name
    for machine in range(8):
        mine = sorted((s.start, s.end) for s in slots.values() if s.machine == machine)
        assert all(a[1] <= b[0] + 1e-9 for a, b in zip(mine, mine[1:])), "two steps at once on one machine"
    times = plan_times(steps, [1, 8, 1000])
    spans = times["makespan_minutes"]
    assert spans["1"] == times["serial_minutes"] > spans["8"] >= times["critical_path_minutes"]
    assert spans["1000"] == times["critical_path_minutes"]
    assert times["critical_path"][-1] == "tables"


def test_a_selection_drops_needs_outside_it_and_bad_input_is_one_line(tmp_path):
    guide = select(plan("quick", tmp_path), ["guide"])
    assert all(needs == () for needs in needs_within(guide).values())  # their files come from an earlier run
    with pytest.raises(ReproduceError, match="step a needs b, which does not come before it"):
        needs_within([step("a", 1, "b"), step("b", 1)])
    for bad in (0, True, 2.5):
        with pytest.raises(ReproduceError, match=f"machines={bad!r}; expected a whole number of machines >= 1"):
            schedule([step("a", 1)], bad)
