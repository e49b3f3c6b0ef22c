"""``sb3-mprs``: train, evaluate, render, reproduce the paper's tables and figures, benchmark.

::

    sb3-mprs train --method mprs --scenario 4v6 --budget 1000000 --out-dir outputs/train/mprs
    sb3-mprs evaluate outputs/train/mprs/model.zip --scenario 4v6 --episodes 100
    sb3-mprs evaluate scanline --scenario 4v6
    sb3-mprs render outputs/train/mprs/model.zip --gif episode.gif --png trajectory.png
    sb3-mprs reproduce table3 --workers 2                   # quick budget, 5 seeds, report in docs/results/
    sb3-mprs reproduce table5 --full --backend ray --address auto
    sb3-mprs bench --experiments table3 table5 --workers 2

Every subcommand's options are the fields of its dataclass in :mod:`sb3_mprs.cli.options` (their
docstrings are the ``--help``; `tyro <https://brentyi.github.io/tyro/>`_ builds the parser).

Errors are one line on stderr, ``sb3-mprs: error: <what is wrong and what to do>``, never a
traceback: a usage error (an unknown method, scenario, experiment or override key, a value of the
wrong type or out of range, an unreadable or mismatched model file, an ``--out-dir`` that is a file
or not writable, another spec under ``train``'s ``--out-dir``) exits with status 2, a failure while
running (a run that crashed, a file that could not be written) with 1, Ctrl-C (or SIGTERM, or SIGHUP) with
130.  ``--debug`` anywhere on the line (or ``SB3_MPRS_DEBUG=1`` in the environment) prints the traceback too.

Trust boundary: a model ``.zip`` is unpickled when it is loaded, which can run code; the command
loads only the files named on its command line (and the run folders under ``--out-dir`` that it
wrote), so give it only files you trust.

``--env KEY=VALUE ...`` (several pairs after one flag) overrides :class:`~sb3_mprs.envs.SearchConfig`
fields, ``--algo`` :class:`~sb3_mprs.MPRSPPO` arguments, ``--shaping``
:class:`~sb3_mprs.ShapingConfig` fields, and for the ``qmix``/``masac`` runs ``--benchmarl`` BenchMARL
``ExperimentConfig`` fields, ``--benchmarl-algo`` the algorithm's config (``QmixConfig``,
``MasacConfig``; ``[ALGO.]KEY=VALUE``, e.g. ``masac.alpha_init=0.1``) and ``--benchmarl-model``
``MlpConfig`` fields; values are JSON (``--env grid_size=6 outward_bias=0``, ``--benchmarl lr=0.0003``).
``--benchmarl-reward-scale FLOAT`` multiplies the training rewards of the ``qmix``/``masac`` runs (their
evaluations stay in the world's units).
``reproduce --scenario-budget SCENARIO=AGENT_STEPS ...`` gives scenarios their own budgets (``fig12`` scales
2v3's and 6v9's from 4v6's ``--budget`` by their number of UAVs unless ``--no-scale-budgets``).

The package, one job per module: :mod:`~sb3_mprs.cli.options` (the options of each subcommand, checked, and
the spec they build), :mod:`~sb3_mprs.cli.inputs` (the checks of the paths they name),
:mod:`~sb3_mprs.cli.parse` (tyro, and its boxed errors as one line), :mod:`~sb3_mprs.cli.flags` (the library's
messages naming the flags the user typed: ``--n-envs``, ``--env grid_size``, not ``RunSpec.n_envs``),
:mod:`~sb3_mprs.cli.commands` (what each subcommand does: call the library) and :func:`main` (the exit statuses).
The ``KEY=VALUE`` parsing and the checks of model files are the library's (:mod:`sb3_mprs.experiments.overrides`,
:mod:`sb3_mprs.experiments.model_file`).  torch and Stable-Baselines3 are imported once the command line is
parsed, so ``sb3-mprs --help`` and a usage error are quick.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import traceback
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

from sb3_mprs.cli.commands import HANDLERS, TRAIN_LOCK, UsageError
from sb3_mprs.cli.options import SUBCOMMANDS, Bench, Evaluate, Render, Reproduce, Train
from sb3_mprs.cli.parse import DEBUG_ENV, DEBUG_FLAG, parse_args, split_debug

__all__ = [
    "DEBUG_ENV",
    "DEBUG_FLAG",
    "SUBCOMMANDS",
    "TRAIN_LOCK",
    "Bench",
    "Evaluate",
    "Render",
    "Reproduce",
    "Train",
    "UsageError",
    "main",
]


def _fail(message: str, code: int, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    hint = "" if debug else f" (rerun with {DEBUG_FLAG} for the traceback)" if code == 1 else ""
    print(f"sb3-mprs: error: {' '.join(message.split())}{hint}", file=sys.stderr)
    return code


def _one_line_warnings() -> None:
    """Show a :class:`~sb3_mprs.experiments.runner.folders.DamagedRunWarning` as one line on stderr."""
    from sb3_mprs.experiments.runner.folders import show_damaged_runs_in_one_line

    show_damaged_runs_in_one_line()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``sb3-mprs``.

    Every error ends as one line on stderr (``sb3-mprs: error: ...``) and an exit status; the
    traceback is printed only with ``--debug`` (anywhere in ``argv``) or ``SB3_MPRS_DEBUG=1``.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    :return: the exit status: 0 success, 1 a run failed, 2 a usage error (bad option, value or input
        file), 130 interrupted
    """
    try:
        with _sigterm_as_interrupt():  # from the first instant (parsing takes a second); restored on the way out
            argv, debug = split_debug(list(sys.argv[1:] if argv is None else argv))
            args, code = parse_args(argv)
            if code is not None:
                return code
            with warnings.catch_warnings():
                _one_line_warnings()  # (imports the runner, torch with it: a Ctrl-C may come here too)
                return _handle(args, argv, debug)
    except KeyboardInterrupt:  # outside _handle's own: while parsing or importing
        return _interrupted()


TERMINATING: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)
)
"""The signals, besides SIGINT, that a command takes as a Ctrl-C (SIGHUP: its terminal closed; not on Windows)."""


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP handled as a Ctrl-C while the command runs: one line, status 130, the pool's workers
    stopped.  A signal the process ignores (``nohup`` ignores SIGHUP) stays ignored.  Only the first of these
    signals (SIGINT included) interrupts: the second, while the command stops (its workers, its files), is let go,
    where it used to break that off half-way, printing three more lines; a third ends the process at once, in one
    line (for a stop that hangs).

    Only in the main thread (``signal`` allows no other); the pool's ``spawn`` workers start with the default.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signals = 0

    def interrupt(signum: int, frame: Any) -> None:
        nonlocal signals
        signals += 1
        if signals == 1:
            raise KeyboardInterrupt
        if signals >= 3:
            print("sb3-mprs: interrupted (forced, while stopping: rerun to resume)", file=sys.stderr, flush=True)
            os._exit(130)

    ignored = signal.SIG_IGN
    handled = (signal.SIGINT, *TERMINATING)
    previous = {sig: signal.signal(sig, interrupt) for sig in handled if signal.getsignal(sig) is not ignored}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _interrupted() -> int:
    print("sb3-mprs: interrupted (finished runs are kept; rerun to resume)", file=sys.stderr)
    return 130


def _handle(args: Any, argv: list[str], debug: bool) -> int:
    """Run the subcommand's handler and turn every error into one line and an exit status (see :func:`main`)."""
    from sb3_mprs.experiments.model_file import ModelFileError
    from sb3_mprs.experiments.runner import ExperimentError
    from sb3_mprs.experiments.storage import DamagedFileError

    try:
        return HANDLERS[type(args)](args, argv)
    except (UsageError, ModelFileError) as err:
        return _fail(str(err), 2, debug)
    except ImportError as err:  # an optional extra that is not installed
        return _fail(str(err), 2, debug)
    except ExperimentError as err:
        if debug:
            traceback.print_exc()
        print(f"sb3-mprs: {err}", file=sys.stderr)  # one line per failed run
        return 1
    except KeyboardInterrupt:
        return _interrupted()
    except DamagedFileError as err:  # a file the package wrote, damaged: its message names it and what to do
        return _fail(str(err), 1, debug)
    except OSError as err:
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        return _fail(f"{err.strerror or err}{where}: check the path and its permissions", 1, debug)
    except Exception as err:  # noqa: BLE001 - the last net: one line, the traceback with --debug
        return _fail(f"{type(err).__name__}: {err}", 1, debug)
