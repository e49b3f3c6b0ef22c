"""How two specs of one run differ: :func:`spec_differences` lists the fields, :func:`first_differences` says them
on one line.

A recorded ``spec.json`` (:meth:`.RunSpec.record`) holds the whole resolved world and the algorithm's arguments, so
the full list runs to thousands of characters: every message (the runner's
:func:`~sb3_mprs.experiments.runner.folders.check_recorded_spec`, ``sb3-mprs train``'s check of its ``--out-dir``)
shows the first few, each cut short, and how many more.

No torch or Stable-Baselines3 import: the command line checks its ``--out-dir`` with it before it loads them.
"""

from __future__ import annotations

from typing import Any

from sb3_mprs.experiments.spec.run import RunSpec

SHOWN_DIFFERENCES = 3
"""How many of the fields in which two specs differ a message shows (then ``and N more``)."""
DIFFERENCE_WIDTH = 100
"""Characters of one difference a message shows (a field's whole value, the resolved world, runs to thousands)."""
_FIRST_FIELDS = ("method", "scenario", "seed", "budget")


def spec_differences(recorded: dict[str, Any], spec: RunSpec) -> list[str]:
    """The fields in which a recorded ``spec.json`` differs from ``spec``, as ``"field: old -> new"``.

    ``spec.json`` holds :meth:`.RunSpec.record`: the spec's fields and what they resolved to (the whole world,
    the shaping config, the algorithm's arguments), so a folder made under other defaults differs in
    ``resolved`` (a ``spec.json`` written before that record existed too).
    """
    new = spec.record()
    return [
        f"{key}: {recorded.get(key)!r} -> {new.get(key)!r}"
        for key in sorted(set(recorded) | set(new))
        if recorded.get(key) != new.get(key)
    ]


def first_differences(diff: list[str]) -> str:
    """The differences of :func:`spec_differences` (``"field: old -> new"``) for a one-line message: the run's
    identity first (method, scenario, seed, budget) and ``resolved``, derived from the others, last;
    :data:`SHOWN_DIFFERENCES` of them, each cut to :data:`DIFFERENCE_WIDTH` characters, then ``and N more``."""

    def rank(entry: str) -> int:
        field = entry.partition(":")[0]
        return _FIRST_FIELDS.index(field) if field in _FIRST_FIELDS else len(_FIRST_FIELDS) + (field == "resolved")

    ordered = sorted(diff, key=rank)  # stable: the other fields keep their (sorted) order
    cut = DIFFERENCE_WIDTH - 3
    shown = [d if len(d) <= DIFFERENCE_WIDTH else d[:cut] + "..." for d in ordered[:SHOWN_DIFFERENCES]]
    rest = len(ordered) - len(shown)
    return "; ".join(shown) + (f"; and {rest} more" if rest else "")
