"""The ``sb3-mprs`` console script: a Ctrl-C (or SIGTERM) from the first instant ends in one line and status 130.

``import sb3_mprs.cli`` takes about a second (the package loads NumPy, SciPy and PettingZoo), and a signal
during an import would print the interpreter's traceback.  This module, outside the package so that importing
it imports nothing heavy, catches the interrupt of those imports and hands over to :func:`sb3_mprs.cli.main`,
which handles it from then on (``sb3-mprs: interrupted ...``, status 130).  SIGTERM is treated as a Ctrl-C
here and, from then on, by the command itself (which also stops the runs of its worker processes).
"""

from __future__ import annotations

import signal
import sys
from types import FrameType

INTERRUPTED = 130
"""The exit status of an interrupted command (128 + SIGINT)."""


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def main() -> int:
    """Import the CLI with SIGINT and SIGTERM turned into ``KeyboardInterrupt``, then run it."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        from sb3_mprs.cli import main as cli_main
    except KeyboardInterrupt:
        print("sb3-mprs: interrupted (while starting; nothing was written)", file=sys.stderr)
        return INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
