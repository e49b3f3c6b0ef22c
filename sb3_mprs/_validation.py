"""Argument checks shared by the whole package: one wording for every ``TypeError``/``ValueError``.

Each check names the argument, states the rule (type and allowed range) and quotes the value received,
e.g. ``seed must be an int in [0, inf), got -1``.  ``bool`` is never accepted as a number (``True`` is an
``int`` in Python, but ``n_envs=True`` is a mistake), and NumPy scalars are accepted wherever the Python
type is.  A wrong type raises ``TypeError``; a value of the right type outside its range raises ``ValueError``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Collection
from typing import Any

import numpy as np

SEED_MAX = 2**31 - 1
"""The largest seed the package takes, for training and evaluation alike (``sb3-mprs --seed``, ``RunSpec.seed``,
:func:`sb3_mprs.evaluate`).  Episodes seeded ``seed .. seed + n - 1`` with ``n <= SEED_MAX`` stay within
NumPy's ``2**32 - 1``; ``check_int(name, seed, 0, SEED_MAX)`` is the check."""

NUMPY_SEED_MAX = 2**32 - 1
"""The largest seed of one env (``env.reset(seed=...)``, a copy of :func:`sb3_mprs.make_vec_env`): NumPy's bound,
which ``make_vec_env`` also checks ``seed + n_envs - 1`` against."""


def interval(low: float | None, high: float | None, low_open: bool = False, high_open: bool = False) -> str:
    """The range ``[low, high]`` as text (``None`` = unbounded), e.g. ``"[1, inf)"`` or ``"(0.0, 1.0)"``."""
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    return f"{left}{'-inf' if low is None else low}, {'inf' if high is None else high}{right}"


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def check_int(
    name: str,
    value: Any,
    low: int | None = None,
    high: int | None = None,
    *,
    allow_none: bool = False,
) -> int | None:
    """``value`` as an ``int`` in ``[low, high]`` (``None`` bound = unbounded).

    :param name: the argument as the caller knows it (``"n_envs"``, ``"SearchConfig.grid_size"``)
    :param value: what was passed
    :param low: smallest allowed value, or ``None``
    :param high: largest allowed value, or ``None``
    :param allow_none: accept ``None`` (returned as is)
    :return: ``int(value)``, or ``None`` when allowed and given
    :raises TypeError: not an integer (``bool`` included)
    :raises ValueError: outside ``[low, high]``
    """
    if value is None and allow_none:
        return None
    rule = f"{'None or ' if allow_none else ''}an int in {interval(low, high)}"
    if _is_bool(value) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be {rule}, got {value!r} ({type(value).__name__})")
    number = int(value)
    if (low is not None and number < low) or (high is not None and number > high):
        raise ValueError(f"{name} must be {rule}, got {value!r}")
    return number


def check_real(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_none: bool = False,
) -> float | None:
    """``value`` as a finite ``float`` in the interval from ``low`` to ``high`` (open ends as asked).

    :param name: the argument as the caller knows it
    :param value: what was passed
    :param low: lower bound, or ``None``
    :param high: upper bound, or ``None``
    :param low_open: exclude ``low`` itself
    :param high_open: exclude ``high`` itself
    :param allow_none: accept ``None`` (returned as is)
    :return: ``float(value)``, or ``None`` when allowed and given
    :raises TypeError: not a real number (``bool`` included)
    :raises ValueError: NaN, infinite, or outside the interval
    """
    if value is None and allow_none:
        return None
    rule = f"{'None or ' if allow_none else ''}a finite number in {interval(low, high, low_open, high_open)}"
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be {rule}, got {value!r} ({type(value).__name__})")
    number = float(value)
    ok = math.isfinite(number)
    if low is not None:
        ok = ok and (number > low if low_open else number >= low)
    if high is not None:
        ok = ok and (number < high if high_open else number <= high)
    if not ok:
        raise ValueError(f"{name} must be {rule}, got {value!r}")
    return number


def check_bool(name: str, value: Any) -> bool:
    """``value`` if it is a ``bool`` (NumPy's included), else ``TypeError``."""
    if not _is_bool(value):
        raise TypeError(f"{name} must be a bool, got {value!r} ({type(value).__name__})")
    return bool(value)


def check_choice(name: str, value: Any, choices: Collection[Any]) -> Any:
    """``value`` if it is one of ``choices``, else ``ValueError`` listing them."""
    try:
        ok = value in choices
    except TypeError:  # unhashable value against a set/dict
        ok = False
    if not ok:
        raise ValueError(f"{name} must be one of {sorted(choices, key=str)}, got {value!r}")
    return value
