"""One crash-safe file writer for the whole package (renders, exported actors, experiment results)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def atomic_write(path: str | os.PathLike, write: Callable[[str], None], *, create_parents: bool = True) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then move it onto ``path`` in one ``os.replace``.

    A reader sees the old file or the complete new one, never a prefix; on any error the temporary
    file is removed and ``path`` is left as it was.

    :param path: the target file
    :param write: writes the content to the path it is given
    :param create_parents: create missing parent folders (else raise ``FileNotFoundError``)
    :return: the target as a ``Path``
    """
    target = Path(path)
    if create_parents:
        target.parent.mkdir(parents=True, exist_ok=True)
    elif not target.parent.is_dir():
        raise FileNotFoundError(f"folder {str(target.parent)!r} of {str(target)!r} does not exist")
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target
