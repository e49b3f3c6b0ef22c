"""The ``sb3-mprs`` console script: a Ctrl-C (or SIGTERM, or SIGHUP: the terminal closed) from the first instant to
the last ends in one line and status 130.

``import sb3_mprs.cli`` takes about a second (the package loads NumPy, SciPy and PettingZoo), and a signal
during an import would print the interpreter's traceback.  This module, outside the package so that importing
it imports nothing heavy, catches the interrupt of those imports and hands over to :func:`sb3_mprs.cli.main`,
which handles it from then on (``sb3-mprs: interrupted ...``, status 130).  SIGTERM and SIGHUP are treated as a
Ctrl-C here and, from then on, by the command itself (which also stops the runs of its worker processes); a signal
the process was started with ignored (``nohup`` ignores SIGHUP) stays ignored.

After the command the interpreter shuts down: it joins its threads and runs its ``atexit`` callbacks, where a
signal gets the one line and status 130 too (:func:`_late_interrupt`); then it would restore the signals'
default actions and free every module (half a second or more once torch is loaded), where a Ctrl-C killed the
process without a word (the shell said 130).  The command's output is written and its status decided by then,
so the last ``atexit`` callback (:func:`_exit_now`) flushes the standard streams and ends the process with that
status, leaving the freeing to the system.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
from types import FrameType
from typing import Any

INTERRUPTED = 130
"""The exit status of an interrupted command (128 + SIGINT)."""
LATE_LINE = "sb3-mprs: interrupted (while exiting: the command had finished)"
"""What a signal after the command, during the interpreter's shutdown, prints (with the status 130)."""

TERMINATING: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)
)
"""The signals, besides SIGINT, that end a command as a Ctrl-C does (SIGHUP does not exist on Windows)."""

_status: int | None = None
"""The command's exit status once it has returned (as the program's entry point): :func:`_exit_now` exits with it."""


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def _late_interrupt(signum: int, frame: FrameType | None) -> None:
    """A signal after the command, while the interpreter still runs Python code (joining threads, ``atexit``)."""
    print(LATE_LINE, file=sys.stderr, flush=True)
    os._exit(INTERRUPTED)  # not through the rest of the shutdown, which would print a traceback


def _exit_now() -> None:
    """The last ``atexit`` callback: flush stdout and stderr and exit with the command's status, before the
    interpreter restores the signals' default actions and frees its modules (no Python handler runs there)."""
    if _status is None:  # main() was not the program's entry point, or it did not return
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can be said on it
            pass
    os._exit(_status)


atexit.register(_exit_now)  # registered first, so run last (atexit is last in, first out)


def handle_terminating(handler: Any) -> dict[signal.Signals, Any]:
    """Install ``handler`` for each of :data:`TERMINATING` that the process does not ignore; return what it replaced."""
    previous: dict[signal.Signals, Any] = {}
    for sig in TERMINATING:
        if signal.getsignal(sig) is not signal.SIG_IGN:  # ignored from the start (nohup): left ignored
            previous[sig] = signal.signal(sig, handler)
    return previous


def restore(previous: dict[signal.Signals, Any]) -> None:
    """Put back the handlers :func:`handle_terminating` replaced."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def main() -> int:
    """Import the CLI and run it with SIGINT, SIGTERM and SIGHUP turned into ``KeyboardInterrupt`` (the command
    installs its own handling as it starts, and puts these back when it ends)."""
    global _status
    previous = handle_terminating(_interrupt)
    try:
        from sb3_mprs.cli import main as cli_main
    except KeyboardInterrupt:
        restore(previous)
        print("sb3-mprs: interrupted (while starting; nothing was written)", file=sys.stderr)
        return INTERRUPTED
    try:
        code = cli_main()
        if getattr(sys.modules.get("__main__"), "main", None) is main:  # the console script (not a test calling it)
            # the command is over: what is left is the shutdown; an interrupted command has said so already, and a
            # second kill (sent before the first had its effect) is let go, not a second line and a cut shutdown
            late = signal.SIG_IGN if code == INTERRUPTED else _late_interrupt
            if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
                signal.signal(signal.SIGINT, late)
            handle_terminating(late)
            _status = code
        else:
            restore(previous)
    except KeyboardInterrupt:  # after the command's own handling, before the lines above
        restore(previous)
        print(LATE_LINE, file=sys.stderr)
        return INTERRUPTED
    return code


if __name__ == "__main__":
    sys.exit(main())
