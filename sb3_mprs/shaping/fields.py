"""``Potential``: what the fusion shaping fuses, a named function of global states; the search world's three fields.

A potential is a name and a function of a batch of global states, ``(B, S) -> (B,)``.
:class:`~sb3_mprs.ShapingConfig` fuses the search world's fields it names (``fields``) and any
user potentials (``potentials``) with the paper's adaptive Dirichlet weights, one rule for all: the
callback calls every potential on the same raw global states (never a normalised observation).

>>> import numpy as np
>>> from sb3_mprs.shaping import Potential, ShapingConfig
>>> near = Potential("near", lambda states: -np.abs(states[:, :2]).sum(axis=1))
>>> ShapingConfig(potentials=(near,))   # fuses "near" alone (fields default to none when potentials are given)

The search fields are instances too (:func:`search_potentials`): three :class:`Potential` objects over
one evaluator, which computes the three fields of a batch of states once (the compiled kernel reads all
three in one pass) and serves each field its column.

The global states a potential receives are one per env copy: ``obs["state"]`` of the copy's first agent
without any agent-specific suffix (the search world's ``critic_state="agent_id"`` one-hot, a foreign env's
``agent_id`` one-hot), as the env made them (under SB3's ``VecNormalize``: ``get_original_obs()``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Protocol

import numpy as np

from sb3_mprs.envs.state import StateLayout
from sb3_mprs.shaping.potentials import (
    FIELDS,
    check_belief_range,
    compute_potentials,
    potentials_of_sums,
    sum_coefficient,
)


class FieldParameters(Protocol):
    """What the search fields read of a :class:`~sb3_mprs.ShapingConfig` (which imports this module)."""

    @property
    def fields(self) -> tuple[str, ...]: ...
    @property
    def c0(self) -> float: ...
    @property
    def steepness(self) -> float: ...
    @property
    def centre(self) -> float: ...
    @property
    def support_threshold(self) -> float: ...


__all__ = ["FieldParameters", "Potential", "field_kernel", "search_potentials", "state_potentials"]


@dataclass(frozen=True)
class Potential:
    """A potential field to fuse: a name and a function of a batch of global states ``(B, S) -> (B,)``.

    :param name: the name the fusion weight is logged and saved under (``shaping/weight_<name>``)
    :param fn: ``states (B, S) float32 -> potentials (B,)``, finite; a potential is best bounded (the
        paper's fields lie in ``[0, 1]``): the shaping term is ``scale * (gamma * phi(s') - phi(s))``
    """

    name: str
    fn: Callable[[np.ndarray], Any]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(
                f"Potential.name must be a non-empty identifier (it names the logged weight), got {self.name!r}"
            )
        if not callable(self.fn):
            raise TypeError(f"Potential {self.name!r}: fn must be a callable (B, S) -> (B,), got {self.fn!r}")

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """The potentials of ``states`` ``(B, S)`` as float64 ``(B,)``.

        :raises ValueError: ``fn`` returned another shape, or a NaN or an infinity (naming the potential)
        """
        values = np.asarray(self.fn(states), dtype=np.float64)
        expected = (len(states),)
        if values.shape != expected:
            raise ValueError(
                f"potential {self.name!r} returned shape {values.shape} for {len(states)} states of shape "
                f"{tuple(np.shape(states))}; a potential maps (B, S) states to (B,) values, expected {expected}"
            )
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(
                f"potential {self.name!r} returned {values[bad[0]]} for state {int(bad[0])} of the batch "
                f"({bad.size} non-finite values of {values.size}); a potential must be finite"
            )
        return values


def field_kernel() -> ModuleType | None:
    """The compiled field-distance kernel, or ``None`` (numba missing, or ``SB3_MPRS_NUMBA=0``)."""
    if os.environ.get("SB3_MPRS_NUMBA", "1") == "0":
        return None
    try:
        from sb3_mprs.shaping import _kernels
    except ImportError:
        return None
    return _kernels


def state_potentials(
    states: np.ndarray, layout: StateLayout, shaping: FieldParameters, kernel: ModuleType | None = None
) -> np.ndarray:
    """The three fields' potentials ``(B, 3)`` (:data:`~sb3_mprs.shaping.potentials.FIELDS` order) of state vectors.

    :param states: ``(B, size)`` global states or ``(B, critic_size)`` critic states of ``layout`` (or one
        state, returned with ``B = 1``)
    :param layout: the env's state layout
    :param shaping: the potentials' parameters (``c0``, ``steepness``, ``centre``, ``support_threshold``)
    :param kernel: the compiled kernel module (:func:`field_kernel`), which reads the states without
        decoding them, bit-identically; ``None``: decode and :func:`~sb3_mprs.shaping.potentials.compute_potentials`
    :raises ValueError: a state of another width, a UAV off the grid, beliefs outside ``[0, 1]`` or NaN
    """
    if kernel is None:
        decoded = layout.decode(states)
        return compute_potentials(
            decoded.uav_positions,
            decoded.beliefs,
            c0=shaping.c0,
            steepness=shaping.steepness,
            centre=shaping.centre,
            support_threshold=shaping.support_threshold,
        )
    states = layout.split(states)[0]  # checks the width
    if states.ndim == 1:  # one state, as StateLayout.decode takes it
        states = states[None]
    if states.ndim != 2:
        raise ValueError(f"states must be (B, {layout.size}) or ({layout.size},), got shape {states.shape}")
    sums, no_cell, lo, hi = kernel.field_sums(
        np.ascontiguousarray(states, dtype=np.float32),
        layout.n_uavs,
        layout.n_targets,
        layout.grid_size,
        float(shaping.support_threshold),
        sum_coefficient(shaping.c0, shaping.steepness, layout.n_uavs),
    )
    check_belief_range(lo, hi)
    return potentials_of_sums(sums, no_cell, steepness=shaping.steepness, centre=shaping.centre)


class _SearchFields:
    """The three search fields of a batch of states, computed once per batch and served by column.

    The last batch is remembered by identity (the object is held, so its id cannot be reused), so the three
    field potentials called in turn on one array cost one :func:`state_potentials`.
    """

    def __init__(self, layout: StateLayout, shaping: FieldParameters, kernel: ModuleType | None) -> None:
        self.layout, self.shaping, self.kernel = layout, shaping, kernel
        self._states: np.ndarray | None = None
        self._values = np.zeros((0, len(FIELDS)))

    def column(self, states: np.ndarray, index: int) -> np.ndarray:
        if states is not self._states:
            self._values = state_potentials(states, self.layout, self.shaping, kernel=self.kernel)
            self._states = states
        return self._values[:, index]


@dataclass(frozen=True)
class _FieldColumn:
    """``fn`` of a search-field :class:`Potential`: one column of the shared evaluator (picklable)."""

    fields: _SearchFields
    index: int

    def __call__(self, states: np.ndarray) -> np.ndarray:
        return self.fields.column(states, self.index)


def search_potentials(
    layout: StateLayout, shaping: FieldParameters, kernel: ModuleType | None = None
) -> tuple[Potential, ...]:
    """The search fields ``shaping.fields`` names, as :class:`Potential` instances over ``layout``'s global states.

    :param layout: the search world's state layout
    :param shaping: the fields to build and their parameters (``c0``, ``steepness``, ``centre``,
        ``support_threshold``)
    :param kernel: the compiled kernel (:func:`field_kernel`) or ``None`` (decode and compute in numpy)
    """
    shared = _SearchFields(layout, shaping, kernel)
    return tuple(Potential(name, _FieldColumn(shared, FIELDS.index(name))) for name in shaping.fields)
