"""Checks of the files and folders a command line names: the policy to load, the folders and files to write.

Each raises a ``ValueError`` naming the option, the path and what to give instead; the option dataclasses
(:mod:`sb3_mprs.cli.options`) call them in ``__post_init__``, so a bad path is a usage error before anything runs.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from sb3_mprs.experiments.spec import HEURISTIC_METHODS


def check_policy(policy: str) -> None:
    """``ValueError`` unless ``policy`` is a heuristic's name or a readable ``.zip`` file (a saved model)."""
    if policy in HEURISTIC_METHODS:
        return
    path = Path(policy)
    if path.suffix != ".zip" or not path.is_file():
        raise ValueError(
            f"policy must be a saved model (an existing .zip, e.g. outputs/train/model.zip) or one of "
            f"{list(HEURISTIC_METHODS)}, got {policy!r}"
        )
    if not os.access(path, os.R_OK):
        raise ValueError(f"policy {policy!r} is not readable (permission denied); check its permissions")


def link_problem(path: Path) -> str | None:
    """What ``path`` is if it is a symbolic link that leads to nothing: ``"a broken symbolic link (to <target>)"``
    or ``"a symbolic link loop (<path> -> <target>)"``; ``None`` for anything else (a link that leads somewhere)."""
    try:
        target = os.readlink(path)
    except OSError:  # not a link (or a folder above it is one that leads nowhere: the caller asks that one too)
        return None
    try:
        os.stat(path)
    except OSError as err:
        if err.errno == errno.ELOOP:
            return f"a symbolic link loop ({str(path)} -> {target})"
        return f"a broken symbolic link (to {target})"
    return None


def _check_links(option: str, path: Path) -> None:
    """``ValueError`` if ``path``, or a missing folder on the way to it, is a symbolic link that leads to nothing
    (creating the folder would fail with a bare ``File exists``, after the checks)."""
    for part in (path, *path.parents):
        if part.exists():
            return
        problem = link_problem(part)
        if problem is not None:
            what = f"{str(path)!r} is" if part == path else f"{str(path)!r} cannot be created: {str(part)!r} is"
            raise ValueError(
                f"{option} {what} {problem}; remove the link or point it at a folder, or give another {option}"
            )


def check_folder_slot(option: str, folder: Path, name: str, what: str) -> None:
    """``ValueError`` if ``folder/name``, where the command makes a folder, is a file or a link that leads nowhere.

    :param option: the option of ``folder``, for the message (``--out-dir``)
    :param folder: the folder the option names
    :param name: the folder the command makes in it (``runs``, ``table3``)
    :param what: what the command keeps there, for the message (``"the experiment's folder"``, ``"the run folders"``)
    """
    path = folder / name
    problem = link_problem(path)
    if problem is None and path.exists() and not path.is_dir():
        problem = "a file"
    if problem is not None:
        raise ValueError(
            f"{option} {str(folder)!r}: {str(path)!r} is {problem} where the command keeps {what}; move or delete "
            f"it, or give another {option}"
        )


def check_not_input(option: str, path: Path | None, policy: str, what: str) -> None:
    """``ValueError`` if the output file ``path`` is the model file ``policy`` (writing it would destroy the model).

    The paths are compared resolved (through symbolic links), and as files (a hard link) when both exist.

    :param option: the output's option, for the message (``--out``)
    :param path: the file to write (``None``: none)
    :param policy: the policy option (a model path, or a heuristic's name: no file)
    :param what: the command's verb, for the message (``"evaluated"``)
    """
    if path is None or policy in HEURISTIC_METHODS:
        return
    model = Path(policy)
    same = path.resolve() == model.resolve()
    if not same and path.exists() and model.exists():
        try:
            same = os.path.samefile(path, model)
        except OSError:
            same = False
    if same:
        named = "" if str(path) == policy else f" ({policy})"
        raise ValueError(
            f"{option} {str(path)!r} is the model being {what}{named}: writing it would destroy the model; give "
            f"{option} another file"
        )


def _nearest_existing(path: Path) -> Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_out_dir(option: str, path: Path) -> None:
    """``ValueError`` unless ``path`` is a folder this process can write, or can be created as one.

    :param option: the option's name, for the message (``--out-dir``)
    :param path: the folder
    """
    _check_links(option, path)
    if path.exists() and not path.is_dir():
        raise ValueError(
            f"{option} {str(path)!r} is a file, not a folder; give a folder path (it is created if missing)"
        )
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ValueError(f"{option} {str(path)!r} cannot be created: {str(base)!r} is a file; give another folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(
            f"{option} {str(path)!r} is not writable ({str(base)!r}: permission denied); give a folder you can write"
        )
    if base != path:  # os.access says yes to root everywhere (/proc, a read-only mount): try it, leaving nothing
        try:
            os.rmdir(tempfile.mkdtemp(prefix=".sb3-mprs-check-", dir=base))
        except OSError as err:
            raise ValueError(
                f"{option} {str(path)!r} cannot be created in {str(base)!r} ({err.strerror or err}); give a folder "
                f"you can write"
            ) from None


def check_out_file(option: str, path: Path | None) -> None:
    """``ValueError`` unless ``path`` (if given) can be written as a file: not a folder, in a writable folder."""
    if path is None:
        return
    if path.is_dir():
        raise ValueError(f"{option} {str(path)!r} is a folder; give a file path")
    problem = link_problem(path)
    if problem is not None and problem.startswith("a symbolic link loop"):  # (a broken link is written through)
        raise ValueError(f"{option} {str(path)!r} is {problem}; remove the link, or give another file")
    check_out_dir(f"{option}'s folder", path.parent if str(path.parent) else Path("."))
    folder = path.parent if str(path.parent) else Path(".")
    if folder.is_dir():  # os.access says yes to root everywhere: try a file there, before any work is done
        try:
            fd, probe = tempfile.mkstemp(prefix=".sb3-mprs-check-", dir=folder)
        except OSError as err:
            raise ValueError(
                f"{option} {str(path)!r} cannot be written ({err.strerror or err}); give a file in a folder you can "
                f"write"
            ) from None
        os.close(fd)
        os.unlink(probe)


def check_no_folders(option: str, path: Path, names: Sequence[str]) -> None:
    """``ValueError`` if the folder ``path`` holds a folder under one of ``names``, the files a command writes there.

    Such a folder fails the write only once the work is done (``train``'s ``model.zip``, after the training).

    :param option: the option's name, for the message (``--out-dir``)
    :param path: the folder
    :param names: the files the command writes into it
    """
    for name in names:
        if (path / name).is_dir():
            raise ValueError(
                f"{option} {str(path)!r} holds a folder named {name}, where this command writes its {name} file; "
                f"move or delete {str(path / name)!r}, or give another {option}"
            )
