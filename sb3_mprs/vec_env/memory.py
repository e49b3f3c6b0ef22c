"""What ``n_envs`` copies of the search world hold, and the limit :func:`~sb3_mprs.make_vec_env` applies to it.

A copy holds its world's arrays (:meth:`~sb3_mprs.envs.engine.SearchEngine.nbytes_per_copy`: nearly all of
it the targets' motion kernels and beliefs, which grow with ``n_targets x grid_size^2``) and one observation
of each of its UAVs (``"local"`` and ``"state"``, float32).
:func:`estimate_nbytes` counts them on a one-copy engine, so that ``make_vec_env(n_envs=10**9)`` is refused at
once (:func:`check_memory`) instead of allocating until the kernel's out-of-memory killer picks a process, on
a shared machine maybe another one.  Resetting every copy at once briefly needs a few kernel-sized temporaries
per copy beside that (the env page has measurements).
"""

from __future__ import annotations

from sb3_mprs._validation import check_int
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.envs.engine import SearchEngine
from sb3_mprs.envs.observations import spaces

__all__ = ["DEFAULT_MAX_MEMORY_BYTES", "check_memory", "estimate_nbytes", "format_bytes"]

DEFAULT_MAX_MEMORY_BYTES = 4 * 2**30
"""The default ``max_memory_bytes`` of :func:`~sb3_mprs.make_vec_env`: 4 GiB (about 25,000 copies of 4v6 with the
compiled kernels, 14,500 on the numpy path, which keeps a kernel-sized scratch per copy)."""


def estimate_nbytes(config: SearchConfig, n_envs: int) -> int:
    """Bytes that ``n_envs`` copies of ``config``'s world hold once stepped: the world's arrays and the
    observations of every UAV slot.

    :param config: the world
    :param n_envs: number of copies
    :return: the estimate (one copy's bytes, measured on a one-copy engine, times ``n_envs``)
    """
    probe = SearchEngine(config, 1)
    observation, _, _ = spaces(config)
    floats = sum(int(space.shape[0]) for space in observation.spaces.values() if space.shape)
    per_copy = probe.nbytes_per_copy(stepped=True) + config.n_uavs * floats * 4
    return per_copy * n_envs


def check_memory(config: SearchConfig, n_envs: int, max_memory_bytes: int | None) -> None:
    """``ValueError`` when ``n_envs`` copies of ``config``'s world would hold more than ``max_memory_bytes``.

    :param config: the world
    :param n_envs: number of copies (an int >= 1)
    :param max_memory_bytes: the limit in bytes, or ``None`` (no limit)
    :raises ValueError: above the limit, with the estimate and what to do
    """
    limit = check_int("max_memory_bytes", max_memory_bytes, 1, allow_none=True)
    if limit is None:
        return
    total = estimate_nbytes(config, n_envs)
    if total > limit:
        raise ValueError(
            f"n_envs={n_envs} copies of this world would hold about {format_bytes(total)} "
            f"({format_bytes(total // n_envs)} a copy: its {config.n_targets} targets' kernels and beliefs on the "
            f"{config.grid_size} x {config.grid_size} grid, and its UAVs' observations), above max_memory_bytes="
            f"{limit} ({format_bytes(limit)}); use at most {max(1, limit // (total // n_envs))} copies, or pass "
            f"max_memory_bytes=<bytes> (None: no limit)"
        )


def format_bytes(n: int) -> str:
    """``n`` bytes as text in binary units: ``"512 B"``, ``"136.0 KiB"``, ``"4.0 GiB"``."""
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if value < 1024 or unit == "TiB":
            return f"{n} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")
