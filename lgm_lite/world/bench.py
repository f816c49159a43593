"""``world bench``: the oracle's success rates and the world's speed and memory (foundation issue bars).

Trial ``i`` uses seed ``seed + i`` for both a 4-block stack (in the scene's
colour order) and a 4-block row. Timings are wall-clock per primitive, physics
included; rendering is timed on the 224 x 224 observation of each scene.
"""

from __future__ import annotations

import os
import resource
import statistics
import sys
import time
from dataclasses import dataclass

from tqdm import tqdm

from lgm_lite.world.oracle import Oracle
from lgm_lite.world.scene import BlockWorld


@dataclass
class BenchTotals:
    stack_ok: int = 0
    row_ok: int = 0
    grasps: int = 0
    grasps_ok: int = 0

    def add_grasps(self, grasps: list) -> None:
        self.grasps += len(grasps)
        self.grasps_ok += sum(a.success for a in grasps)


def pin_to_one_core() -> bool:
    """Restrict this process to a single CPU core, where the OS allows it."""
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        return True
    except (AttributeError, OSError):
        return False


def peak_rss_mb() -> float:
    """Peak resident memory of this process, in MB (Linux reports KiB)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / 1024 if sys.platform != "darwin" else rss / 2**20


def run_bench(trials: int, seed: int, num_blocks: int = 4, progress: bool = True, one_core: bool = False) -> dict:
    """Run ``trials`` oracle stacks and rows; return the bench metrics.

    With ``one_core`` the whole process is pinned to one CPU core first (the
    CLI does this; a notebook calling in should not have its kernel pinned).
    """
    pinned = pin_to_one_core() if one_core else False
    totals = BenchTotals()
    action_seconds: list[float] = []
    render_ms: list[float] = []
    world = BlockWorld(seed=seed, num_blocks=num_blocks)
    for i in tqdm(range(trials), desc="world bench", unit="trial", disable=not progress, file=sys.stderr):
        for task in ("stack", "row"):
            world.reset(seed + i, num_blocks)
            if task == "stack":
                t0 = time.perf_counter()
                world.observe()
                render_ms.append((time.perf_counter() - t0) * 1000)
                result = Oracle(world).build_stack(world.colors)
                totals.stack_ok += result.success
            else:
                result = Oracle(world).build_row(world.colors)
                totals.row_ok += result.success
            totals.add_grasps(result.grasps)
            action_seconds.extend(a.wall_seconds for a in result.actions)
    world.close()
    return {
        "trials": trials,
        "num_blocks": num_blocks,
        "oracle_stack_success": totals.stack_ok / trials,
        "oracle_row_success": totals.row_ok / trials,
        "grasp_success": totals.grasps_ok / max(totals.grasps, 1),
        "grasps": totals.grasps,
        "actions": len(action_seconds),
        "seconds_per_action_median": statistics.median(action_seconds) if action_seconds else float("nan"),
        "render_ms_median": statistics.median(render_ms) if render_ms else float("nan"),
        "peak_rss_mb": peak_rss_mb(),
        "one_core": pinned,
    }


def domain_bench(scenes: int, frames: int, seed: int, num_blocks: int = 4, progress: bool = True,
                 one_core: bool = False) -> dict:  # fmt: skip
    """What the shifted camera (:mod:`lgm_lite.world.domain`) costs and changes, on ``scenes`` scenes (seeds
    ``seed`` on) of ``frames`` frames each: milliseconds on top of a render (the issue's bar: 5), the share of
    the blocks' pixels without depth, how far its heightmap and colour lie from the training renderer's, and how often
    the arm is in view. Labelled as simulated."""
    import numpy as np

    from lgm_lite.world.domain import LABEL, TABLE_HEIGHT, ShiftedDomain

    pinned = pin_to_one_core() if one_core else False
    domain = ShiftedDomain(seed=seed)
    apply_ms, holes, depth_error, colour_shift, arms = [], [], [], [], 0
    for i in tqdm(range(scenes), desc="shifted scenes", disable=not progress, file=sys.stderr):
        with BlockWorld(seed=seed + i, num_blocks=num_blocks, domain=domain) as world:
            clean = world.camera.render(world._body_to_block)
            arms += world._shift.arm is not None
            domain.calibrated(clean, world.workspace)  # the rig's calibration, once per process, is not timed
            for frame in range(frames):
                t0 = time.perf_counter()  # the sensor's effects and the calibrated projection: all a frame adds
                seen = domain.calibrated(domain.apply(clean, world._shift, frame, world.spec.seed), world.workspace)
                apply_ms.append((time.perf_counter() - t0) * 1000)
            with BlockWorld(seed=seed + i, num_blocks=num_blocks) as ideal:
                truth = ideal.observe()
            raised = truth.depth > TABLE_HEIGHT  # on the table a hole reads as the table does
            holes.append(float((seen.depth[raised] == 0).mean()) if raised.any() else 0.0)
            depth_error.append(float(np.abs(seen.depth - truth.depth).mean() * 1000))
            colour_shift.append(float(np.abs(seen.color.astype(np.float32) - truth.color).mean()))
    return {"domain": LABEL, "scenes": scenes, "frames": frames, "apply_ms_median": statistics.median(apply_ms),
            "apply_ms_p90": float(np.percentile(apply_ms, 90)), "block_hole_share": statistics.mean(holes),
            "depth_error_mm_mean": statistics.mean(depth_error),
            "colour_error_levels_mean": statistics.mean(colour_shift),
            "arm_in_view_share": arms / scenes, "one_core": pinned}  # fmt: skip
