"""Crash-safe files: atomic writes (temporary file + :func:`os.replace`) and typed CSV rows.

Every file an experiment keeps is written to a temporary file in the target's directory and moved
onto its name in one :func:`os.replace`, so a reader (or a resumed run) sees either the old file or
the complete new one, never a prefix.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sb3_mprs._files import atomic_write

__all__ = [
    "DamagedFileError",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "read_json",
    "read_rows",
    "write_rows",
]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""

    def write(tmp: str) -> None:
        Path(tmp).write_bytes(data)

    return atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, data: Any) -> Path:
    """Write ``data`` as indented, key-sorted JSON to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return repr(value)  # shortest round-trip text: reading it back gives the same float
    return str(value)


def rows_to_csv(rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> str:
    """CSV text of ``rows`` with the columns ``fields`` (``None`` and NaN as empty cells)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(fields)
    for row in rows:
        missing = [f for f in fields if f not in row]
        if missing:
            raise KeyError(f"row lacks the column(s) {missing}: {dict(row)}")
        writer.writerow([_cell(row[f]) for f in fields])
    return buffer.getvalue()


def write_rows(path: str | os.PathLike, rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> Path:
    """Write ``rows`` as CSV to ``path`` atomically (see :func:`rows_to_csv`)."""
    return atomic_write_text(path, rows_to_csv(rows, fields))


class DamagedFileError(ValueError):
    """A file the package wrote cannot be read back as written (cut short, edited): the message names the
    file, what is wrong and what to do.

    :param path: the file
    :param problem: what is wrong with it (``"row 5 is cut short ..."``)
    :param todo: what to do about it
    """

    def __init__(self, path: str | os.PathLike, problem: str, todo: str = "delete the file or its run folder") -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}; {todo}")


def read_rows(path: str | os.PathLike, types: Mapping[str, type]) -> list[dict[str, Any]]:
    """Read a CSV of :func:`write_rows` back, converting each column with ``types`` (empty cell -> ``None``).

    :param path: the CSV file, gzip-compressed if its name ends in ``.gz``
    :param types: column -> ``int``, ``float``, ``bool`` or ``str``; columns not listed stay strings
    :return: one dict per row
    :raises DamagedFileError: a row has fewer or more cells than the header (a file cut mid-row, or
        edited), or a cell does not parse as its column's type (the row is counted from 1 after the header)
    """
    try:
        return _read_rows(path, types)
    except (EOFError, gzip.BadGzipFile, UnicodeDecodeError) as err:  # a compressed file cut short, or not text
        raise DamagedFileError(path, f"cannot be read to its end ({type(err).__name__}: {err})") from None


def _read_rows(path: str | os.PathLike, types: Mapping[str, type]) -> list[dict[str, Any]]:
    opener = gzip.open if Path(path).suffix == ".gz" else open
    rows: list[dict[str, Any]] = []
    with opener(path, "rt", newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            raise DamagedFileError(path, "is empty (no header row)")
        for n, cells in enumerate(reader, start=1):
            if not cells:  # a blank line, which csv.DictReader skips too
                continue
            if len(cells) != len(header):
                how = "cut short" if len(cells) < len(header) else "has extra cells"
                raise DamagedFileError(
                    path, f"row {n} {how} ({len(cells)} of {len(header)} cells: the file was truncated or edited?)"
                )
            row: dict[str, Any] = {}
            for key, text in zip(header, cells, strict=True):
                kind = types.get(key, str)
                try:
                    row[key] = _parse(text, kind)
                except ValueError:
                    raise DamagedFileError(path, f"row {n}, column {key}: {text!r} is not a {kind.__name__}") from None
            rows.append(row)
    return rows


def read_json(path: str | os.PathLike, todo: str = "delete the file or its run folder") -> Any:
    """A JSON file the package wrote, read back; a damaged one is a :class:`DamagedFileError` naming what is wrong.

    :param path: the file
    :param todo: what the error tells the reader to do
    :raises DamagedFileError: the file is empty, cut short (it ends inside a JSON value), not JSON, or not UTF-8
    :raises OSError: the file cannot be read
    """
    data = Path(path).read_bytes()
    if not data.strip():
        raise DamagedFileError(path, "is empty", todo)
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise DamagedFileError(path, f"is not UTF-8 text (byte {err.start})", todo) from None
    except json.JSONDecodeError as err:
        text = err.doc.strip()
        # the package writes objects and lists: one that does not close was cut short (a crash, a partial copy)
        if err.pos >= len(text) or (text[:1] in "{[" and text[-1:] not in "}]"):
            problem = f"is cut short: it ends inside a JSON value after {len(data)} bytes"
        else:
            problem = f"is not JSON: {err.msg} at line {err.lineno}, column {err.colno}"
        raise DamagedFileError(path, problem, todo) from None


def _parse(text: str, kind: type) -> Any:
    if text == "":
        return None
    if kind is bool:
        return text == "true"
    if kind is int:
        return int(text)
    if kind is float:
        return float(text)
    return text


def is_run_time(value: Any) -> bool:
    """Whether ``value`` is a run time in seconds: a finite number >= 0 (not a bool, a text or NaN), as ``done.json``
    and the checkpoints record them."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0
