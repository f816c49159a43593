"""Exercises for notebooks 01-07: the checks that tell a student whether an answer is right.

Each notebook has exercise cells (tagged ``exercise``): a function or a value for the student to write,
with a hint, that starts as ``raise NotImplementedError``. The cell after it (tagged ``check``) hands the
answer to a checker in this package, one module per notebook (e.g. :mod:`lgm_lite.exercises.block_world`),
which tries it against the library's own implementation on fresh cases and prints what is right or wrong.

A checker never raises: an unanswered exercise prints "not answered yet", so the notebooks run as they are
under nbmake; it returns True only for a right answer. The worked answers live in ``notebooks/solutions/``,
whose check cells ``assert`` the checker's verdict, so nbmake also proves that every exercise can be solved
and that its check accepts a right answer (``tests/test_exercises.py`` shows that each rejects wrong ones).
"""

from __future__ import annotations

from collections.abc import Callable

RIGHT, WRONG, OPEN = "✓", "✗", "…"


def verdict(name: str, attempt: Callable[[], tuple[bool, str]]) -> bool:
    """Run ``attempt`` (which tries the student's answer and returns ``(right, message)``), print the verdict
    for exercise ``name``, and return whether the answer is right.

    A ``NotImplementedError`` means the exercise is still open; any other exception is a wrong answer,
    reported by its type and message (one line), never raised.
    """
    try:
        right, message = attempt()
    except NotImplementedError:
        print(f"{OPEN} Exercise {name}: not answered yet (the cell still raises NotImplementedError).")
        return False
    except Exception as exc:  # a student's answer may fail in any way: say how, do not stop the notebook
        first = (str(exc).splitlines() or [""])[0]
        print(f"{WRONG} Exercise {name}: your answer raised {type(exc).__name__}: {first}")
        return False
    print(f"{RIGHT if right else WRONG} Exercise {name}: {message}")
    return bool(right)


def open_first(call: Callable[[], object]) -> None:
    """Call an answer once on a cheap input before a checker builds its (slow) cases, so that an unanswered
    exercise is told at once: only ``NotImplementedError`` escapes; any other failure is judged on the real
    cases, where the message can say more."""
    try:
        call()
    except NotImplementedError:
        raise
    except Exception:  # a wrong answer: judged on the real cases, with a better message
        pass


def close(a: float, b: float, tolerance: float = 1e-6) -> bool:
    """Whether two numbers agree to ``tolerance`` (absolute, or relative for large ones)."""
    return abs(float(a) - float(b)) <= tolerance * max(1.0, abs(float(b)))
