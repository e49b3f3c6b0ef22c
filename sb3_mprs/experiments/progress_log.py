"""A run's SB3 training log (``progress.csv``): plain while the run trains, gzip-compressed once it has finished.

SB3's CSV logger writes ``progress.csv`` in the run's ``.partial`` folder as it trains, and a resumed
run's attempts are merged into it (:mod:`~sb3_mprs.experiments.checkpoint`).  When the run has
finished, :func:`~sb3_mprs.experiments.runner.run.claim_and_run` replaces it with ``progress.csv.gz``
(:func:`compress`): the same bytes, gzip at level 9, about 0.39 of the size.  The header holds no
file name and the modification time 0, so a log always compresses to the same file: converting a
folder twice changes nothing.

A reader names the run folder and gets the log in either form: :func:`find`, :func:`read_text`,
:func:`read_progress`.  ``sb3-mprs train`` (:func:`~sb3_mprs.experiments.runner.run.execute`, no run-folder
protocol) leaves ``progress.csv`` plain.

Nothing records a checksum of the log: ``done.json``'s ``results_sha256`` is that of ``results.csv``,
which stays plain (the reports read it).

Convert the logs of the finished runs (folders with ``done.json``) of results folders made before
the runner compressed them, or copied in from elsewhere (:func:`compress_finished`, :func:`main`)::

    python benchmarks/compress_progress_logs.py results/calibrated_5m [more results folders]
"""

from __future__ import annotations

import argparse
import gzip
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_mprs.experiments.storage import atomic_write_bytes, read_rows

PLAIN = "progress.csv"
"""SB3's CSV log in a run folder, as its logger writes it."""
COMPRESSED = PLAIN + ".gz"
"""The log of a finished run: :data:`PLAIN` gzip-compressed."""
LEVEL = 9
"""gzip compression level."""


def compress_bytes(data: bytes) -> bytes:
    """``data`` gzip-compressed at :data:`LEVEL`, with no file name and modification time 0 in the header."""
    return gzip.compress(data, compresslevel=LEVEL, mtime=0)


def compress(folder: str | os.PathLike) -> bool:
    """Replace ``folder``'s :data:`PLAIN` log by :data:`COMPRESSED` (atomically; read back before the plain one goes).

    Idempotent: a folder without a plain log is left as it is.  A compressed log beside a plain one (a
    conversion killed before it deleted the plain log, or a resumed run's new log) is rewritten unless
    it already holds the plain log's bytes.

    :param folder: a run folder
    :return: whether there was a plain log to compress
    """
    folder = Path(folder)
    plain, packed = folder / PLAIN, folder / COMPRESSED
    if not plain.is_file():
        return False
    data = plain.read_bytes()
    if not packed.is_file() or _unpacked(packed) != data:
        atomic_write_bytes(packed, compress_bytes(data))
    if _unpacked(packed) != data:
        raise OSError(f"{packed} does not read back as {plain}; {plain} is kept")
    plain.unlink()
    return True


def _unpacked(path: Path) -> bytes | None:
    try:
        return gzip.decompress(path.read_bytes())
    except (OSError, EOFError):  # not gzip, or truncated
        return None


def find(folder: str | os.PathLike) -> Path:
    """The training log of the run folder ``folder``: :data:`PLAIN` if present, else :data:`COMPRESSED`.

    :raises FileNotFoundError: neither is there (e.g. a heuristic run, which trains nothing)
    """
    folder = Path(folder)
    for name in (PLAIN, COMPRESSED):
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(f"{folder} holds no training log ({PLAIN} or {COMPRESSED})")


def read_text(folder: str | os.PathLike) -> str:
    """The text of ``folder``'s training log (:func:`find`), decompressed if need be."""
    path = find(folder)
    data = path.read_bytes()
    return (gzip.decompress(data) if path.name == COMPRESSED else data).decode("utf-8")


def read_progress(folder: str | os.PathLike, types: dict[str, type] | None = None) -> list[dict[str, Any]]:
    """The rows of ``folder``'s training log (:func:`find`), as :func:`~sb3_mprs.experiments.storage.read_rows`.

    :param folder: a run folder
    :param types: column -> type (default: every cell a string; empty cells ``None``)
    """
    return read_rows(find(folder), types or {})


def compress_finished(out_dir: str | os.PathLike) -> list[Path]:
    """:func:`compress` the log of every finished run (``runs/<run_id>/done.json``) under ``out_dir``.

    Runs still in progress (``runs/<run_id>.partial/``) are left alone: their log is still being written.

    :param out_dir: an experiment output folder (e.g. ``results/calibrated_5m``)
    :return: the run folders whose log was compressed by this call
    """
    runs = Path(out_dir) / "runs"
    if not runs.is_dir():
        raise FileNotFoundError(f"{Path(out_dir)} has no runs/ folder: give an experiment output folder")
    return [done.parent for done in sorted(runs.glob("*/done.json")) if compress(done.parent)]


def main(argv: Sequence[str] | None = None) -> int:
    """``benchmarks/compress_progress_logs.py OUT_DIR...``: :func:`compress_finished` each (exit 2: no runs/ folder)."""
    parser = argparse.ArgumentParser(
        prog="compress_progress_logs.py",
        description="Compress the progress.csv of every finished run under each results folder to "
        "progress.csv.gz (idempotent).",
    )
    parser.add_argument("out_dirs", nargs="+", type=Path, metavar="OUT_DIR", help="experiment output folder")
    args = parser.parse_args(argv)
    code = 0
    for out_dir in args.out_dirs:
        try:
            done = compress_finished(out_dir)
        except FileNotFoundError as err:
            print(f"error: {err}", file=sys.stderr)
            code = 2
            continue
        print(f"{out_dir}: compressed {len(done)} training log(s)")
    return code
