"""A headless JupyterLab server and a headless Chromium, for the browser test of the command panel.

:func:`browser_gate` decides whether the test runs: it needs Debian's ``chromium`` package (``.ci/run``
installs it with apt; browser downloads are not available) and the ``playwright`` Python package, which
drives that Chromium through its ``executable_path``. Without either the test skips with the reason and the
command that would install it; with ``LGM_REQUIRE_BROWSER`` set (``.ci/run`` sets it once the install
worked) it fails instead, in one line, so it cannot skip there unnoticed.

:func:`jupyterlab` starts ``jupyter lab`` on a free localhost port with a token, serving a folder of
notebooks copied for the test (nothing is ever saved over the repository's own notebooks), with its own
settings folder: the notebook renders every cell (no windowing, so a cell's widgets stay in the page), and
JupyterLab neither fetches news nor checks for updates on this offline machine.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

REQUIRE_VAR = "LGM_REQUIRE_BROWSER"
CHROMIUM_VAR = "LGM_CHROMIUM"
"""The Chromium binary to drive (default: ``chromium`` on the PATH, as Debian's package installs it)."""
CHROMIUM_ARGS = [
    "--no-sandbox",  # CI runs as root, where Chromium's sandbox cannot start
    "--disable-gpu",
    "--use-angle=swiftshader",  # WebGL on the CPU, so that meshcat's three.js view renders without a GPU
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    # an offline machine refuses Chromium's own connections to Google's services: never make them
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
LAB_SETTINGS = {
    "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
    "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {"fetchNews": "false", "checkForUpdates": False},
}
START_SECONDS = 90


def chromium_path() -> str | None:
    """The Chromium to drive, or None where none is installed."""
    name = os.environ.get(CHROMIUM_VAR, "chromium")
    return shutil.which(name)


def missing_reason() -> str | None:
    """None when Chromium and Playwright are both here; otherwise what is missing and how to install it."""
    if chromium_path() is None:
        return (f"no Chromium ({os.environ.get(CHROMIUM_VAR, 'chromium')!r} is not on the PATH): "
                "install Debian's package with `apt-get install chromium`, as .ci/run does")  # fmt: skip
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "no Playwright: `pip install -r requirements.txt` installs it (no browser download is needed)"
    return None


def browser_gate() -> None:
    """Skip the calling test with the reason when the browser is missing, or fail when it is required."""
    reason = missing_reason()
    if reason is None:
        return
    if os.environ.get(REQUIRE_VAR, "").strip() not in ("", "0"):
        pytest.fail(f"{REQUIRE_VAR}={os.environ[REQUIRE_VAR]}, so this may not skip: {reason}", pytrace=False)
    pytest.skip(reason)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _write_settings(folder: Path) -> None:
    for name, values in LAB_SETTINGS.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))


def _wait_until_up(url: str, server: subprocess.Popen, log: Path) -> None:
    deadline = time.monotonic() + START_SECONDS
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise RuntimeError(f"jupyter lab exited with {server.returncode}: {log.read_text()[-2000:]}")
        try:
            with urllib.request.urlopen(url, timeout=2) as reply:
                if reply.status == 200:
                    return
        except OSError:
            time.sleep(0.5)
    raise RuntimeError(f"jupyter lab did not answer {url} within {START_SECONDS} s: {log.read_text()[-2000:]}")


@contextmanager
def jupyterlab(notebooks: list[Path], folder: Path, env: dict[str, str]) -> Iterator[str]:
    """Serve copies of ``notebooks`` from ``folder`` with JupyterLab; yields the base URL with its token.

    ``env`` is the server's environment, which its kernels inherit. The server is stopped on exit.
    """
    root, settings = folder / "notebooks", folder / "lab-settings"
    root.mkdir(parents=True)
    for nb in notebooks:
        shutil.copy(nb, root / nb.name)
    _write_settings(settings)
    token, port = os.urandom(12).hex(), free_port()
    env = {**env, "JUPYTERLAB_SETTINGS_DIR": str(settings), "JUPYTERLAB_WORKSPACES_DIR": str(folder / "workspaces")}
    log = folder / "jupyterlab.log"
    args = [sys.executable, "-m", "jupyterlab", "--no-browser", f"--port={port}", "--ip=127.0.0.1",
            f"--ServerApp.root_dir={root}", f"--IdentityProvider.token={token}",
            "--LabApp.expose_app_in_browser=True",  # window.jupyterapp: the test waits on the notebook model
            "--allow-root"]  # fmt: skip
    with open(log, "w") as out:
        server = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=root)
    base = f"http://127.0.0.1:{port}"
    try:
        _wait_until_up(f"{base}/api/status?token={token}", server, log)
        yield f"{base}/lab/tree/{{name}}?token={token}"
    finally:
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
