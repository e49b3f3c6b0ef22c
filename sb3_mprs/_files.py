"""One crash-safe file writer for the whole package (renders, exported actors, experiment results)."""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path


def _create_temporary(folder: Path, name: str) -> str:
    """Create an empty, uniquely named file in ``folder`` with mode ``0o666`` less the process umask.

    ``tempfile.mkstemp`` would make it ``0o600``; creating it with ``os.open(..., 0o666)`` lets the kernel
    apply the umask, so the package never has to read (and thereby change) it.
    """
    for _ in range(100):
        tmp = folder / f".{name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return str(tmp)
    raise FileExistsError(f"could not create a temporary file beside {str(folder / name)!r}")


def atomic_write(path: str | os.PathLike, write: Callable[[str], None], *, create_parents: bool = True) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then move it onto ``path`` in one ``os.replace``.

    A reader sees the old file or the complete new one, never a prefix; on any error the temporary
    file is removed and ``path`` is left as it was.

    :param path: the target file
    :param write: writes the content to the path it is given
    :param create_parents: create missing parent folders (else raise ``FileNotFoundError``)
    :return: the target as a ``Path``
    :raises IsADirectoryError: the target is a folder (before anything is written)
    :raises OSError: writing or moving failed; an error about the temporary file is raised about the target
    """
    target = Path(path)
    if target.is_dir():
        raise IsADirectoryError(f"cannot write {target}: it is a folder; remove it or give another path")
    if create_parents:
        target.parent.mkdir(parents=True, exist_ok=True)
    elif not target.parent.is_dir():
        raise FileNotFoundError(f"folder {str(target.parent)!r} of {str(target)!r} does not exist")
    tmp = _create_temporary(target.parent, target.name)
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        if err.filename == tmp or err.filename2 == tmp:  # name the file the caller asked for, not our temporary
            raise type(err)(err.errno, f"{err.strerror} (while writing {target})", str(target)) from err
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target
