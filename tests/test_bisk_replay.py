"""The sequential replay of lgm_lite/bisk/replay.py and the stack-limit ceiling of the calibration (issue 30)."""

from __future__ import annotations

import numpy as np

from lgm_lite.bisk.calibration import stack_limit_ceiling
from lgm_lite.bisk.examples import Move
from lgm_lite.bisk.feasibility import StateVerdict
from lgm_lite.bisk.loader import Configuration, Note
from lgm_lite.bisk.replay import DEPARTURE_GRID, ReplayState, passing_states, replay_configuration, replay_search

SIDE = 0.1524
H = SIDE / 2  # a block's centre height on the table (board units, y up)
STILL = [0.0, 0.0, 0.0, 1.0]


def _configuration(states: list[list[list[float]]]) -> Configuration:
    rotations = np.array([[STILL] * len(states[0])] * len(states), float)
    notes = tuple(Note(s, s + 1, ("move it",)) for s in range(len(states) - 1))
    return Configuration("train", "made_up", 0, SIDE, np.array(states, float), rotations, notes)


def test_a_stable_stack_replays_as_annotated():
    """Block 1 goes squarely onto block 0: the replay stays where the annotation says."""
    replay = replay_configuration(_configuration([[[0, H, 0], [0.6, H, 0]], [[0, H, 0], [0, 3 * H, 0]]]))
    assert len(replay) == 2
    assert all(s.departure < 0.05 and s.rotation < 3 for s in replay)


def test_the_replay_carries_a_fall_into_the_next_state():
    """State 1 puts block 1 in the air, where it falls to the table; state 2 moves block 0 under it, which makes
    a stable stack as annotated. Judged on its own, state 2 stands; replayed, block 0 lands where block 1 fell, so
    the replay departs from the annotation in state 1 and stays away in state 2."""
    from lgm_lite.bisk.feasibility import check_configuration

    states = [[[0.6, H, 0], [-0.6, H, 0]], [[0.6, H, 0], [0, 3 * H, 0]], [[0, H, 0], [0, 3 * H, 0]]]
    config = _configuration(states)
    replay = replay_configuration(config)
    assert replay[0].departure < 0.05
    assert replay[1].departure > 0.5 and replay[2].departure > 0.5
    assert replay[2].total_departure >= replay[2].departure
    alone = check_configuration(config, "lgm")
    assert alone[2].feasible and not alone[1].feasible
    assert replay_configuration(config) == replay  # deterministic


def test_a_block_turned_in_place_is_put_at_its_new_orientation():
    """The annotation turns block 0 by 30° about the vertical without moving it: the replay takes the new pose."""
    import math

    config = _configuration([[[0, H, 0], [0.6, H, 0]], [[0, H, 0], [0.6, H, 0]]])
    half = math.radians(30) / 2
    config.rotations[1, 0] = [0.0, math.sin(half), 0.0, math.cos(half)]  # board y is up
    replay = replay_configuration(config)
    assert replay[1].rotation < 3 and replay[1].departure < 0.05


def _states(departures: list[float]) -> list[ReplayState]:
    return [ReplayState(d, d, 0.0) for d in departures]


def test_passing_states_stop_at_the_first_failure_and_leave_out_the_final_state():
    replay = [_states([0.0, 0.3, 0.0, 0.0])]
    assert passing_states(replay, 0.25, None, stop_at_first=True) == [[True, False, False, False]]
    assert passing_states(replay, 0.25, None, stop_at_first=False) == [[True, False, True, False]]
    assert passing_states(replay, 0.25, None, False, exclude_final=False) == [[True, False, True, True]]
    assert passing_states(replay, None, None, False, exclude_final=False) == [[True] * 4]


def _moves(states: int) -> list[Move]:
    return [Move("train", "cfg0", 0, s, s, s + 1, (0,), ("move it",)) for s in range(states - 1)]


def test_the_replay_search_finds_a_cut_at_the_first_departure():
    """The 'authors' keep the moves before the first state that departs by more than 0.25 sides: the search finds
    a tolerance between the departures (the loosest of equals) and that the replay stops at the first failure."""
    replay = [_states([0.0, 0.0, 0.3, 0.1, 0.1, 0.0])]
    moves = _moves(6)
    paper = {moves[0].key}
    feasible = [[True] * 6]
    found = replay_search(moves, replay, feasible, paper, [m.key for m in moves])
    assert found["alone"]["best"] == {"departure": 0.25, "rotation": None, "stop_at_first": True}
    assert found["alone"]["agreement"]["jaccard"] == 1.0
    assert found["with_criteria"] == found["alone"]
    assert found["grid"] == {k: list(v) for k, v in DEPARTURE_GRID.items()}
    none_feasible = [[False] * 6]
    assert replay_search(moves, replay, none_feasible, paper, [m.key for m in moves])["with_criteria"][
        "agreement"]["kept"] == 0  # fmt: skip


def test_the_stack_limit_ceiling_picks_each_configurations_own_limit():
    """Two configurations cut at different stack counts (1 and 3): no one limit fits both, one per configuration
    does; a configuration that never stacks takes the loosest (off)."""
    counts = [[0, 0, 1, 2, 3, 4], [0, 1, 2, 3, 4, 5], [0, 0, 0, 0]]
    limits = [1, 3, 9]
    moves, verdicts, paper = [], [], set()
    for c, (states, limit) in enumerate(zip(counts, limits)):
        verdicts.append([StateVerdict("feasible", 0.0, 0.0, 0.0, 0.0, -1, 0.0, n) for n in states])
        for s in range(len(states) - 1):
            move = Move("train", f"cfg{c}", c, s, s, s + 1, (0,), ("move it",))
            moves.append(move)
            if max(states[s], states[s + 1]) <= limit and s + 1 < len(states) - 1:
                paper.add(move.key)
    ceiling = stack_limit_ceiling(moves, verdicts, paper)
    assert ceiling["agreement"]["jaccard"] == 1.0
    assert ceiling["limits"] == {"1": 1, "3": 1, "off": 1}
    assert stack_limit_ceiling(moves, verdicts, paper) == ceiling
