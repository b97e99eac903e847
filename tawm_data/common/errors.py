"""One-line user errors for every command-line entry point, and one line on Ctrl-C or SIGTERM."""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

T = TypeVar("T")

INTERRUPTED_EXIT = 130  # the shell's code for a process ended by SIGINT
TERMINATED_EXIT = 143  # ... and by SIGTERM (128 + 15)


class UserError(Exception):
    """Bad input: the message says what was wrong and what to do. Nothing has been written."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM, with the line saying what was kept and how to resume."""

    def __init__(self, line: str, terminated: bool = False) -> None:
        super().__init__(line)
        self.terminated = terminated


class Terminated(KeyboardInterrupt):
    """SIGTERM (what Dask, job schedulers and containers send), unwound as Ctrl-C is."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated()


@contextlib.contextmanager
def on_interrupt(kept: Callable[[], str]) -> Iterator[None]:
    """Inside this block, Ctrl-C or SIGTERM reports ``kept()`` (evaluated then): what was kept and how to resume."""
    try:
        yield
    except Interrupted:
        raise  # an inner block already said what it kept
    except KeyboardInterrupt as err:
        try:
            line = kept()
        except Exception:  # the report itself must never end in a traceback
            line = "what was written so far is kept; rerun the same command to continue"
        raise Interrupted(line, terminated=isinstance(err, Terminated)) from None


def cli_main(fn: Callable[[], T]) -> Callable[[], T]:
    """Run a CLI entry point, turning a :class:`UserError` into one line on stderr and exit code 2,
    and Ctrl-C or SIGTERM into one line saying what was kept and how to resume (exit code 130 or 143)."""

    @functools.wraps(fn)
    def wrapper() -> T:
        main_thread = threading.current_thread() is threading.main_thread()  # signals go to it alone
        previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
        try:
            return fn()
        except UserError as err:
            print(f"error: {err}", file=sys.stderr)
            raise SystemExit(2) from None
        except KeyboardInterrupt as err:
            terminated = isinstance(err, Terminated) or getattr(err, "terminated", False)
            line = err if isinstance(err, Interrupted) else "the command did not finish; run it again"
            print(f"\n{'terminated (SIGTERM)' if terminated else 'interrupted'}: {line}", file=sys.stderr)
            raise SystemExit(TERMINATED_EXIT if terminated else INTERRUPTED_EXIT) from None
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)

    return wrapper
