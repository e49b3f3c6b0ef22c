"""The command line as options: tyro parses ``argv`` into a subcommand's dataclass, and its errors become one line.

tyro prints a usage error as a box (UTF-8 or ASCII, wrapped at the terminal width); :func:`parse_args`
captures it and prints ``sb3-mprs: error: <its sections joined by ;> (see sb3-mprs <command> --help)``
instead, with exit status 2.  Help goes to stdout as tyro lays it out.

No torch or Stable-Baselines3 import: ``sb3-mprs --help`` and a usage error load neither.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import re
import sys
from collections.abc import Iterator, Sequence
from typing import Annotated, Any, Union

import tyro

from sb3_mprs.cli.options import SUBCOMMANDS
from sb3_mprs.cli.overrides import KEY_VALUE_OPTIONS

DEBUG_FLAG = "--debug"
"""Anywhere on the command line: print the traceback of an error too."""
DEBUG_ENV = "SB3_MPRS_DEBUG"
"""Environment variable: ``SB3_MPRS_DEBUG=1`` does what ``--debug`` does."""
DEBUG_HELP = f"{DEBUG_FLAG} (anywhere, or {DEBUG_ENV}=1): show the traceback of an error"
"""What the help says of :data:`DEBUG_FLAG`."""
DESCRIPTION = (
    "MPRS-MAPPO (Hong et al., Drones 2025) for Stable-Baselines3: train, evaluate, render, reproduce "
    f"the paper's tables and figures, benchmark. {DEBUG_HELP}."
)
"""The top of ``sb3-mprs --help``."""


def split_debug(argv: Sequence[str]) -> tuple[list[str], bool]:
    """``argv`` without :data:`DEBUG_FLAG`, and whether tracebacks are asked for (the flag, or :data:`DEBUG_ENV`)."""
    debug = DEBUG_FLAG in argv or os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no")
    return [a for a in argv if a != DEBUG_FLAG], debug


def command_type() -> Any:
    """The Union of the subcommands that tyro parses (each named, with its docstring as description)."""
    return Union[  # noqa: UP007 - tyro reads a Union of annotated subcommand types
        tuple(
            Annotated[cls, tyro.conf.subcommand(name, description=f"{(cls.__doc__ or '').strip()} ({DEBUG_HELP})")]
            for name, cls in SUBCOMMANDS.items()
        )
    ]


_RULE = re.compile(r"[-─━=+╭╮╰╯\s]*(?:[A-Za-z][\w ]*\w)?[-─━=+╭╮╰╯\s]*")


def _is_rule(line: str) -> bool:
    """A box's rule or title line (``╭─ Value error ───╮``, ``────``, ``- Value error ---``)."""
    return bool(_RULE.fullmatch(line)) and re.search(r"[-─━=]{3,}", line) is not None


def one_line(text: str) -> str:
    """tyro's boxed error (UTF-8 or ASCII box) as one line: its sections joined by ``;``, help pointers left out."""
    sections: list[list[str]] = [[]]
    for raw in text.splitlines():
        line = raw.strip().strip("│┃|").strip()
        if _is_rule(line):
            sections.append([])
        elif line:
            sections[-1].append(line)
    if len(sections) > 1 and len(sections[0]) == 1:  # an ASCII box: its title line, then a rule
        sections = sections[1:]
    kept = [" ".join(" ".join(lines).split()) for lines in sections if lines]
    kept = [k for k in kept if not k.startswith(("For full helptext", "Argument helptext"))]
    return re.sub(r"^Error parsing [A-Z]\w*: ", "", "; ".join(kept))


def repeated_option(argv: list[str]) -> tuple[str, int] | None:
    """The first option that ``argv`` gives twice or more (``--budget 5 --budget=6`` too) and how many times, or
    ``None``: tyro, as argparse, would keep the last one without a word."""
    counts: dict[str, int] = {}
    for token in argv:
        if token.startswith("--"):
            option = token.partition("=")[0]
            counts[option] = counts.get(option, 0) + 1
    return next(((option, n) for option, n in counts.items() if n > 1), None)


def repeated_message(option: str, times: int) -> str:
    """What :func:`parse_args` says of an option given ``times`` times."""
    how = f"give every KEY=VALUE after one {option}" if option in KEY_VALUE_OPTIONS else "give it once"
    return f"{option} is given {times} times, and only the last would count; {how}"


def path_options() -> dict[str, str]:
    """Every option of a subcommand that takes a path (``--out-dir``, ``--out``, ``--gif``...), and what it names:
    ``"folder"`` or ``"file"``."""
    return {
        "--" + field.name.replace("_", "-"): "folder" if field.name.endswith("_dir") else "file"
        for cls in SUBCOMMANDS.values()
        for field in dataclasses.fields(cls)
        if "Path" in str(field.type)
    }


def empty_path(argv: list[str]) -> str | None:
    """The message for the first path option given an empty value (``--out-dir ''``, ``--out=``), or ``None``.

    A path parses ``''`` as ``Path('.')``: ``--out-dir "$UNSET"`` would write into the current folder.
    """
    options = path_options()
    for index, token in enumerate(argv):
        option, equals, value = token.partition("=")
        if option not in options:
            continue
        given = value if equals else (argv[index + 1] if index + 1 < len(argv) else None)
        if given is not None and not given.strip():
            return f"{option} is empty ({given!r}); give a {options[option]} path (an unset shell variable?)"
    return None


def parse_args(argv: list[str]) -> tuple[Any, int | None]:
    """Run tyro on ``argv``: ``(the options, None)``, or ``(None, exit status)`` after help or a usage error."""
    if any(a in ("-h", "--help") for a in argv):  # help: tyro prints it to stdout as it likes
        try:
            return tyro.cli(command_type(), args=argv, prog="sb3-mprs", description=DESCRIPTION), None
        except SystemExit as exit_:
            return None, exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 2)
    repeated = repeated_option(argv)
    problem = repeated_message(*repeated) if repeated else empty_path(argv)
    if problem:
        command = next((a for a in argv if a in SUBCOMMANDS), "")
        print(f"sb3-mprs: error: {problem} (see sb3-mprs {command} --help)".replace("  ", " "), file=sys.stderr)
        return None, 2
    captured = io.StringIO()
    try:
        with _wide_terminal(), contextlib.redirect_stderr(captured):
            return tyro.cli(command_type(), args=argv, prog="sb3-mprs", description=DESCRIPTION), None
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 2)
        text = captured.getvalue()
        if code and text.strip():
            command = next((a for a in argv if a in SUBCOMMANDS), "")
            help_hint = f"sb3-mprs {command} --help".replace("  ", " ")
            print(f"sb3-mprs: error: {one_line(text)} (see {help_hint})", file=sys.stderr)
        elif text:
            sys.stderr.write(text)
        return None, code


@contextlib.contextmanager
def _wide_terminal() -> Iterator[None]:
    """Let tyro lay its error out on one long line (it wraps at the terminal width, read from ``COLUMNS``)."""
    before = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100000"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = before
