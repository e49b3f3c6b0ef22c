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

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_json", "atomic_write_text", "read_rows", "write_rows"]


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


def read_rows(path: str | os.PathLike, types: Mapping[str, type]) -> list[dict[str, Any]]:
    """Read a CSV of :func:`write_rows` back, converting each column with ``types`` (empty cell -> ``None``).

    :param path: the CSV file, gzip-compressed if its name ends in ``.gz``
    :param types: column -> ``int``, ``float``, ``bool`` or ``str``; columns not listed stay strings
    :return: one dict per row
    """
    opener = gzip.open if Path(path).suffix == ".gz" else open
    with opener(path, "rt", newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        return [{k: _parse(v, types.get(k, str)) for k, v in row.items()} for row in reader]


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
