"""The process's global random states (numpy's legacy generator, torch's, Python's, CUDA's when in use): read and set
together, where a checkpoint keeps them."""

from __future__ import annotations

import random
from collections.abc import Mapping
from typing import Any

import numpy as np


def global_rng_state() -> dict[str, Any]:
    """numpy's legacy global generator (SB3's minibatch permutations draw from it), torch's, Python's, and CUDA's
    where it is initialised."""
    import torch

    state: dict[str, Any] = {
        "numpy": np.random.get_state(),  # noqa: NPY002
        "torch": torch.get_rng_state(),
        "python": random.getstate(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_global_rng_state(state: Mapping[str, Any]) -> None:
    """Put back a state :func:`global_rng_state` gave."""
    import torch

    np.random.set_state(state["numpy"])  # noqa: NPY002
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
