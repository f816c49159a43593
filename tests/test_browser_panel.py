"""Notebook 05's command panel as a person uses it: in JupyterLab, in a real (headless) Chromium.

The test starts JupyterLab on localhost (``tests/jupyterlab_session.py``), opens a copy of notebook 05 in
Debian's Chromium driven by Playwright, and runs the notebook's cells at the quick level, as Run All would,
up to its last cell (which closes the worlds). Then, in the page, it:

1. types a command in a person's words into the panel's text box, key by key, and waits for the line that
   says what the reader understood;
2. clicks Run;
3. checks that the status line reports the typed command as done (the block placed on the named one), that
   a new masks image appears under the panel, that the meshcat viewer's frame loaded a 3D canvas, and that
   the 3D view changed (the arm and the block moved);

and finally runs the last cell, with no cell of the notebook having raised. It saves screenshots of the
panel with the typed command and after Run; with ``LGM_SCREENSHOTS=DIR`` they go to DIR with a provenance
record (``docs/img`` holds the README's pictures, made so), otherwise to the test's temporary folder.

Without Chromium or Playwright it skips with the reason; CI installs both and requires it.
"""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from tests.jupyterlab_session import CHROMIUM_ARGS, browser_gate, chromium_path, jupyterlab

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "05_guided_manipulation.ipynb"
SHOTS_VAR = "LGM_SCREENSHOTS"
RUN_SECONDS = 300
"""At most this long for the notebook's cells at the quick level (about 30 s on a 2-core laptop)."""
STEP_SECONDS = 180
"""At most this long for the panel's Run (a grasp and a place, each simulated in PyBullet)."""

# The notebook's state, read from JupyterLab's own model (window.jupyterapp, see jupyterlab_session).
_STATE_JS = """(upTo) => {
  const panel = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  if (!panel || !panel.content || !panel.sessionContext.session || !panel.sessionContext.session.kernel) {
    return null;
  }
  const cells = panel.content.widgets.slice(0, upTo < 0 ? undefined : upTo).filter(c => c.model.type === 'code');
  const errors = [];
  let pending = 0;
  for (const cell of cells) {
    if (cell.model.executionCount === null) pending += 1;
    for (const out of cell.model.outputs.toJSON()) {
      if (out.output_type === 'error') errors.push(`${out.ename}: ${out.evalue}`.slice(0, 300));
    }
  }
  const lastCode = panel.content.widgets.map(c => c.model.type).lastIndexOf('code');
  return {lastCode, pending, errors, kernel: panel.sessionContext.session.kernel.status};
}"""
_RUN_JS = """async ([index, command]) => {
  const app = window.jupyterapp;
  app.shell.currentWidget.content.activeCellIndex = index;
  await app.commands.execute(command);
}"""


def _wait(page, predicate, seconds: float, what: str):
    """Poll ``predicate()`` until it returns something truthy; fail saying ``what`` did not happen."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        page.wait_for_timeout(250)
    pytest.fail(f"{what} within {seconds:.0f} s", pytrace=False)


def _run_cells(page, index: int, command: str, up_to: int, seconds: float) -> dict:
    """Run JupyterLab's ``command`` with cell ``index`` active, then wait until the cells before ``up_to``
    (-1: all) have run and the kernel is idle; fails on the first cell that raised."""
    page.evaluate(_RUN_JS, [index, command])

    def done():
        state = page.evaluate(_STATE_JS, up_to)
        if state and state["errors"]:
            pytest.fail(f"a cell of {NOTEBOOK.name} raised: {state['errors'][0]}", pytrace=False)
        return state if state and state["pending"] == 0 and state["kernel"] == "idle" else None

    return _wait(page, done, seconds, f"{NOTEBOOK.name}'s cells did not finish")


def _click_and_wait(page, button, status, what: str) -> str:
    """Click ``button``, wait until the kernel has taken the click and is idle again, and return the status
    line then."""
    before = status.inner_text()
    button.click()

    def settled():
        state = page.evaluate(_STATE_JS, -1)
        return state["kernel"] == "idle" and status.inner_text() != before

    _wait(page, settled, STEP_SECONDS, f"{what} did not change the status line (it says {status.inner_text()!r})")
    page.wait_for_timeout(500)  # the last widget messages reach the page
    return status.inner_text().strip()


def _image(png: bytes) -> np.ndarray:
    from matplotlib.image import imread

    return imread(io.BytesIO(png), format="png")[..., :3]


def _shots_dir(tmp_path: Path) -> Path:
    folder = Path(os.environ[SHOTS_VAR]) if os.environ.get(SHOTS_VAR) else tmp_path / "shots"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _kernel_env() -> dict[str, str]:
    """The server's (and so the kernel's) environment: the quick level, and matplotlib's notebook backend, as
    in a person's JupyterLab (CI's ``MPLBACKEND=Agg`` would keep the masks out of the page)."""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env["LGM_QUICK"] = "1"
    return env


def _command_for(colors: list[str]) -> tuple[str, str, str]:
    """A command in a person's words for the panel's fresh scene: the second block onto the first."""
    a, b = colors[1], colors[0]
    return f"put the {a} one on top of the {b} block", a, b


def test_the_panel_runs_a_typed_command_in_jupyterlab(tmp_path):
    browser_gate()
    from playwright.sync_api import sync_playwright

    shots = _shots_dir(tmp_path)
    started = time.monotonic()
    with jupyterlab([NOTEBOOK], tmp_path / "lab", _kernel_env()) as url, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path(), headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 1000})
        page.goto(url.format(name=NOTEBOOK.name))
        state = _wait(page, lambda: page.evaluate(_STATE_JS, -1), 90, "the notebook did not open with a kernel")
        _wait(page, lambda: page.evaluate(_STATE_JS, -1)["kernel"] == "idle", 90, "the kernel did not start")
        last = state["lastCode"]  # the last code cell closes the worlds: run it after the panel is used
        _run_cells(page, last, "notebook:run-all-above", last, RUN_SECONDS)

        panel = page.locator(".lgm-panel")
        panel.scroll_into_view_if_needed()
        status = panel.locator(".lgm-status")
        # The notebook's replay cell reset the panel's world behind its back: a person presses Reset first.
        after = _click_and_wait(page, panel.locator("button.lgm-reset"), status, "Reset")
        assert after.startswith("scene seed "), after
        colors = page.locator(".lgm-panel select").first.locator("option").all_inner_texts()
        assert ", ".join(colors) in after, (colors, after)  # the dropdowns show the new scene's blocks
        command, a, b = _command_for(colors)
        scene = panel.locator(".lgm-scene iframe")
        scene.content_frame.locator("canvas").first.wait_for(state="attached", timeout=60_000)  # meshcat loaded
        page.wait_for_timeout(1500)  # the view draws its first frames
        scene_before = _image(scene.screenshot())
        assert panel.locator(".lgm-masks img").count() == 0  # Reset cleared the last step's masks

        box = panel.locator(".lgm-command input")
        box.click()
        box.press_sequentially(command, delay=20)
        understood = panel.locator(".lgm-understood")
        _wait(page, lambda: "understood:" in understood.inner_text(), 30, f"the reader did not read {command!r}")
        assert f"move {a} onto {b}" in understood.inner_text(), understood.inner_text()
        panel.screenshot(path=shots / "panel_typed.png")

        said = _click_and_wait(page, panel.locator("button.lgm-run"), status, "Run")
        assert re.match(rf"{re.escape(command)}: place {a} on {b}, ok", said), f"after Run the status says {said!r}"
        masks = panel.locator(".lgm-masks img")
        _wait(page, lambda: masks.count() == 1, 30, "no masks image appeared under the panel after Run")
        assert masks.first.evaluate("img => img.complete && img.naturalWidth") > 100
        page.wait_for_timeout(1500)
        moved = np.abs(_image(scene.screenshot()) - scene_before).mean()
        assert moved > 1e-3, f"the meshcat view did not change after Run (mean pixel change {moved:.2e})"
        panel.screenshot(path=shots / "panel_after_run.png")

        _run_cells(page, last, "notebook:run-cell", -1, 120)
        browser.close()
    if os.environ.get(SHOTS_VAR):
        _write_provenance(shots, command, time.monotonic() - started)


def _write_provenance(folder: Path, command: str, seconds: float) -> None:
    """What made the screenshots: the test, the typed command, the commit and the browser."""
    from lgm_lite.provenance import git_commit

    version = subprocess.run([chromium_path(), "--version"], capture_output=True, text=True).stdout.strip()
    record = {"test": "tests/test_browser_panel.py", "notebook": f"notebooks/{NOTEBOOK.name}", "typed": command,
              "shots": ["panel_typed.png", "panel_after_run.png"], "git_commit": git_commit(), "browser": version,
              "wall_seconds": round(seconds, 1), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}  # fmt: skip
    (folder / "panel_screenshots.json").write_text(json.dumps(record, indent=2) + "\n")
