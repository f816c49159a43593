"""``python -m lgm_lite demo``: a seeded scene in which the scripted oracle builds a 4-block stack.

For now the demo shows the world (the foundation issue): it prints every
action, writes a PNG of the first observation and a self-contained HTML
replay under ``./lgm_out/``. A later stage turns it into the language-guided demo.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from lgm_lite.world.oracle import Oracle
from lgm_lite.world.scene import ActionResult, BlockWorld


def _describe(step: int, action: ActionResult) -> str:
    mark = "ok" if action.success else "FAILED"
    what = action.color or "nothing"
    return f"{step:2d}. {action.kind:5s} {what:7s} at pixel {action.pixel} angle {action.angle:+.2f} rad: {mark}"


def run_demo(seed: int = 7, order: list[str] | None = None, out_dir: Path = Path("lgm_out"), as_json: bool = False):
    """Build a stack in ``order`` (default: the scene's colours) and write the replay and PNG."""
    from lgm_lite.viz import ReplayRecorder, save_observation_png

    start = time.perf_counter()
    world = BlockWorld(seed=seed, num_blocks=4 if order is None else len(order), colors=order)
    order = order or world.colors
    out_dir.mkdir(parents=True, exist_ok=True)
    png = save_observation_png(world.observe(), out_dir / "observation.png", colors=world.colors)
    print(f"scene seed {seed}: blocks {', '.join(world.colors)}; goal stack bottom to top: {', '.join(order)}")
    recorder = ReplayRecorder(world)
    recorder.start()
    steps: list[ActionResult] = []

    def report(action: ActionResult) -> None:
        steps.append(action)
        recorder.record_action(action)
        print(_describe(len(steps), action), flush=True)

    result = Oracle(world, on_action=report).build_stack(order)
    recorder.stop()
    html = recorder.to_html(out_dir / "replay.html", title=f"lgm_lite demo, seed {seed}")
    final_png = save_observation_png(world.observe(), out_dir / "final.png", colors=world.colors)
    world.close()
    verdict = "built" if result.success else "did not build"
    print(f"the oracle {verdict} the stack {', '.join(order)} in {len(steps)} actions; final stack: {result.final}")
    print(f"wrote {html}, {png} and {final_png}")
    summary = {
        "seed": seed,
        "goal": order,
        "success": result.success,
        "final_stack": result.final,
        "actions": len(steps),
        "replay": str(html),
        "observation_png": str(png),
        "wall_seconds": round(time.perf_counter() - start, 2),
    }
    if as_json:
        sys.stdout.write(json.dumps(summary) + "\n")
    return summary
