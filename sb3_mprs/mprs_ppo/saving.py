"""The model files of :class:`~sb3_mprs.MPRSPPO`, saved atomically.

- :func:`save_zip`: ``MPRSPPO.save`` to a path writes a temporary file beside the target, fsyncs it and moves it
  onto the target in one ``os.replace`` (:func:`~sb3_mprs._files.atomic_write`): a save that fails part-way (a
  full disk, a kill) leaves the previous file as it was and no temporary file behind.  The target is named
  as SB3 names it (:func:`zip_path`: ``".zip"`` appended to a name without a suffix).

No torch or Stable-Baselines3 import.
"""

from __future__ import annotations

import io
import pathlib
import warnings
from collections.abc import Callable
from typing import Any

from sb3_mprs._files import atomic_write

PathOrFile = str | pathlib.Path | io.BufferedIOBase


def zip_path(path: str | pathlib.Path) -> pathlib.Path:
    """The file SB3's ``save(path)`` writes: ``path``, with ``".zip"`` appended when it has no suffix.

    As SB3's ``open_path``: a target that is a folder is replaced by ``<target>_2`` (with a warning).
    """
    target = pathlib.Path(path)
    while True:
        if target.suffix == "":
            target = pathlib.Path(f"{target}.zip")
        if not target.is_dir():
            return target
        warnings.warn(f"Path '{target}' is a folder. Will save instead to {target}_2", stacklevel=3)
        target = pathlib.Path(f"{target}_2")


def save_zip(save: Callable[[Any], None], path: PathOrFile) -> None:
    """``save(path)`` (SB3's ``save``), atomically when ``path`` is a file path.

    :param save: writes the model to the path or file object it is given
    :param path: a file path (``str`` or ``pathlib.Path``; see :func:`zip_path`) or an open binary file object,
        which ``save`` writes into as SB3 does (the caller owns it: e.g. the checkpoints' in-memory copy)
    """
    if isinstance(path, (str, pathlib.Path)):
        # the temporary name ends in ".tmp": SB3 appends no ".zip" to it
        atomic_write(zip_path(path), save)
    else:
        save(path)
