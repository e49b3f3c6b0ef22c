"""The tests' way to kill a training right after a checkpoint, as a crash would (SIGKILL): no cleanup, no handler."""

from __future__ import annotations

import os
import signal

KILL_AFTER_ENV = "SB3_MPRS_TEST_KILL_AFTER_CHECKPOINT"
"""Test hook: when this environment variable names a file that does not exist, the process that has
just written a checkpoint creates the file and kills itself (SIGKILL): the first attempt of a run
dies after its first checkpoint, the retry does not (``tests/test_resume.py``, ``tests/test_benchmarl_resume.py``)."""


def kill_after_checkpoint() -> None:
    """Kill this process (SIGKILL) if :data:`KILL_AFTER_ENV` names a file that this call is the first to create."""
    marker = os.environ.get(KILL_AFTER_ENV)
    if not marker:
        return
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
    except FileExistsError:
        return
    os.kill(os.getpid(), signal.SIGKILL)
