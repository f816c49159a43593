"""Property-based fuzzing with hypothesis (issue 27, point 7): profiles, the property, and the count.

The property every fuzz test checks: a generated bad input gives **one line** of error (exit status 2 on
the command line, the stage's own error class in the library), never a traceback; a generated input that
happens to be valid gives a valid result. What "valid" means is each test's own check.

Two profiles (registered here, a plugin of the root ``conftest.py``):

* ``ci`` (the default): a small, derandomised run that fits the CI budget: the same inputs on every run.
* ``fuzz``: the full run, fresh random inputs each time; pick it with ``--hypothesis-profile fuzz``:

      python -m pytest tests/test_fuzz_cli.py tests/test_fuzz_inputs.py --hypothesis-profile fuzz

Each test asks for ``examples(weight)``: the profile's ``max_examples`` times its weight. At the end,
pytest's summary counts the distinct inputs each target was given (:func:`tried`): the count the issue's
bar asks for.
"""

from __future__ import annotations

import hashlib
import re
from collections import defaultdict

from hypothesis import HealthCheck, settings

CI_EXAMPLES, FUZZ_EXAMPLES = 12, 120
"""``max_examples`` of a weight-1 test in the ``ci`` and ``fuzz`` profiles."""
LINE = 300
"""The longest error line the property allows (``lgm_lite.cli_support.LINE``)."""

_COMMON = {"deadline": None, "database": None, "print_blob": True,
           "suppress_health_check": [HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                     HealthCheck.filter_too_much, HealthCheck.data_too_large]}  # fmt: skip
settings.register_profile("ci", max_examples=CI_EXAMPLES, derandomize=True, **_COMMON)
settings.register_profile("fuzz", max_examples=FUZZ_EXAMPLES, **_COMMON)
settings.load_profile("ci")  # ``--hypothesis-profile fuzz`` loads the other one after this module

_TRIED: dict[str, set[str]] = defaultdict(set)


def examples(weight: float = 1.0) -> settings:
    """The settings of a fuzz test: the loaded profile's ``max_examples`` times ``weight``."""
    return settings(max_examples=max(1, round(settings.default.max_examples * weight)))


def tried(target: str, value: object) -> None:
    """Count ``value`` as one input given to ``target`` (distinct inputs only, by their repr)."""
    _TRIED[target].add(hashlib.sha1(repr(value).encode("utf-8", "surrogatepass")).hexdigest())


BAR = re.compile(r"\d+%\|")
"""A tqdm progress bar's line (``Loading weights: 100%|####| 103/103``)."""


def check_one_line(message: str, what: str, bars: bool = False) -> None:
    """Assert that ``message`` is one short line of error, no traceback (``what`` names the input); with
    ``bars`` (a command line without ``--no-progress``), progress-bar lines are not counted."""
    lines = [line for line in message.replace("\r", "\n").splitlines()
             if line.strip() and not (bars and BAR.search(line))]  # fmt: skip
    assert len(lines) == 1, f"{what}: expected one line of error, got {len(lines)}:\n{message[:2000]}"
    assert "Traceback" not in message, f"{what}: a traceback:\n{message[:2000]}"
    assert len(lines[0]) <= LINE, f"{what}: an error line of {len(lines[0])} characters (most {LINE})"


def pytest_terminal_summary(terminalreporter) -> None:
    """How many distinct inputs each fuzz target was given in this run, and their total."""
    if not _TRIED:
        return
    counts = {target: len(values) for target, values in sorted(_TRIED.items())}
    profile = settings.get_current_profile_name()
    terminalreporter.write_sep("-", f"fuzz ({profile} profile): {sum(counts.values())} generated inputs")
    for target, count in counts.items():
        terminalreporter.write_line(f"  {count:6d}  {target}")
