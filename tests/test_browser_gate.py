"""The browser test's gate (``tests/jupyterlab_session.py``): it skips with the reason where Chromium is
missing, fails where ``LGM_REQUIRE_BROWSER`` asks for it, and runs where both pieces are here."""

from __future__ import annotations

import os
import stat

import pytest

from tests import jupyterlab_session as lab


def test_a_missing_chromium_skips_with_how_to_install_it(monkeypatch):
    monkeypatch.setenv(lab.CHROMIUM_VAR, "no-such-chromium")
    monkeypatch.delenv(lab.REQUIRE_VAR, raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"'no-such-chromium' is not on the PATH.*apt-get install chromium"):
        lab.browser_gate()


@pytest.mark.parametrize("value, fails", [("1", True), ("0", False), ("", False)])
def test_a_required_browser_may_not_skip(monkeypatch, value, fails):
    monkeypatch.setenv(lab.CHROMIUM_VAR, "no-such-chromium")
    monkeypatch.setenv(lab.REQUIRE_VAR, value)
    with pytest.raises(pytest.fail.Exception if fails else pytest.skip.Exception, match="no-such-chromium"):
        lab.browser_gate()


def test_a_chromium_on_the_path_and_playwright_let_it_run(monkeypatch, tmp_path):
    pytest.importorskip("playwright.sync_api", reason="Playwright is in requirements.txt")
    fake = tmp_path / "chromium"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv(lab.CHROMIUM_VAR, "chromium")
    assert lab.chromium_path() == str(fake) and lab.missing_reason() is None
    lab.browser_gate()  # neither skips nor fails


def test_the_lab_settings_render_every_cell_and_stay_offline(tmp_path):
    lab._write_settings(tmp_path)
    tracker = tmp_path / "@jupyterlab/notebook-extension/tracker.jupyterlab-settings"
    assert '"windowingMode": "none"' in tracker.read_text()
    assert "fetchNews" in (tmp_path / "@jupyterlab/apputils-extension/notification.jupyterlab-settings").read_text()
