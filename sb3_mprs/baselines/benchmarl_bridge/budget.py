r"""SB3's budget in agent-steps translated to BenchMARL's frames (pure arithmetic, no BenchMARL import).

SB3 (and our MAPPO) count *agent-steps*: one step of one UAV. BenchMARL counts *frames*: with all
agents in one group a frame is one step of one environment, carrying every agent
(``Experiment`` adds ``batch.numel()`` with the batch shaped ``(n_envs, time)``). So
``frames = ceil(agent_steps / n_uavs)``; :func:`frame_budget` then splits them into
``n_iters`` collection batches of at most BenchMARL's ``*_collected_frames_per_batch``, each a
multiple of ``n_envs_per_worker``, rounding *up*: the run collects at least the requested
agent-steps and fewer than ``(n_iters * n_envs + 1) * n_uavs`` more (SB3 overshoots to a full
rollout the same way). The count actually collected is
:attr:`~sb3_mprs.baselines.benchmarl_bridge.policy.BenchMARLPolicy.agent_steps`.
"""

from __future__ import annotations

import dataclasses
import os

from sb3_mprs._validation import check_int, check_real


@dataclasses.dataclass(frozen=True)
class FrameBudget:
    """An SB3 budget in agent-steps translated to BenchMARL's frames (one frame = one step of one env).

    :param requested_agent_steps: the budget asked for
    :param n_agents: UAVs per env (agents in BenchMARL's one group)
    :param frames_per_batch: frames collected per iteration (a multiple of ``n_envs``)
    :param n_iters: collection / training iterations
    :param n_envs: env copies collected in series
    """

    requested_agent_steps: int
    n_agents: int
    frames_per_batch: int
    n_iters: int
    n_envs: int

    @property
    def frames(self) -> int:
        """Frames BenchMARL collects: ``n_iters * frames_per_batch`` (its ``max_n_frames``)."""
        return self.n_iters * self.frames_per_batch

    @property
    def agent_steps(self) -> int:
        """Agent-steps collected: ``frames * n_agents`` (>= the requested budget)."""
        return self.frames * self.n_agents


def frame_budget(agent_steps: int, n_agents: int, max_frames_per_batch: int = 6000, n_envs: int = 10) -> FrameBudget:
    """Translate an agent-step budget into BenchMARL's frames and iterations.

    ``frames = ceil(agent_steps / n_agents)``, split into ``n_iters = ceil(frames / max_frames_per_batch)``
    equal batches, each rounded up to a multiple of ``n_envs``.

    :param agent_steps: budget in SB3's unit, one step of one UAV (>= 1)
    :param n_agents: UAVs per env (>= 1)
    :param max_frames_per_batch: BenchMARL's ``*_collected_frames_per_batch``: the largest batch (>= ``n_envs``)
    :param n_envs: BenchMARL's ``*_n_envs_per_worker`` (>= 1)
    :return: the :class:`FrameBudget`
    :raises TypeError: an argument is not an int
    :raises ValueError: an argument is out of its range
    """
    for name, value in (
        ("agent_steps", agent_steps),
        ("n_agents", n_agents),
        ("max_frames_per_batch", max_frames_per_batch),
        ("n_envs", n_envs),
    ):
        check_int(name, value, 1)
    steps, agents, max_batch, envs = int(agent_steps), int(n_agents), int(max_frames_per_batch), int(n_envs)
    if max_batch < envs:
        raise ValueError(
            f"max_frames_per_batch ({max_batch}) must be >= n_envs ({envs}): every batch holds at "
            f"least one step of each env copy; raise max_frames_per_batch or lower n_envs"
        )
    frames = -(-steps // agents)
    n_iters = -(-frames // max_batch)
    per_batch = -(-frames // n_iters)
    per_batch = envs * -(-per_batch // envs)
    return FrameBudget(
        requested_agent_steps=steps, n_agents=agents, frames_per_batch=per_batch, n_iters=n_iters, n_envs=envs
    )


# --------------------------------------------------------------------------- the replay buffer's memory
REPLAY_MEMORY_SHARE = 0.75
"""The largest share of this machine's physical memory that one off-policy run's full replay buffer may take
(:func:`check_replay_memory`): past it the run would be killed for memory when its buffer fills, late in the
run, after hours of training. The check is per run: runs in parallel (``--workers``) share the memory, and a
container's limit may be below the machine's memory, so size ``off_policy_memory_size`` for all of them."""


def replay_frame_bytes(n_agents: int, observation_size: int, state_size: int) -> int:
    """Bytes of one frame in BenchMARL's replay buffer: float32 observations and state, and their successors.

    ``8 * (n_agents * observation_size + state_size)`` (4 bytes, twice: now and next), which dominates; the
    actions, rewards and flags add a few bytes per agent. 4v6 (257 local, 1,397 state): 19,400 bytes.

    :param n_agents: agents per frame (UAVs)
    :param observation_size: length of one agent's observation
    :param state_size: length of the global state
    :return: bytes per frame
    """
    for name, value in (("n_agents", n_agents), ("observation_size", observation_size), ("state_size", state_size)):
        check_int(name, value, 0 if name == "state_size" else 1)
    return 8 * (int(n_agents) * int(observation_size) + int(state_size))


def physical_memory_bytes() -> int | None:
    """This machine's physical memory in bytes (``sysconf``), or ``None`` where the OS does not say."""
    try:
        pages, page_size = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows), or no such name
        return None
    return int(pages * page_size) if pages > 0 and page_size > 0 else None


def check_replay_memory(
    memory_size: int, frame_bytes: int, total_bytes: int | None, share: float = REPLAY_MEMORY_SHARE
) -> None:
    """Refuse a replay buffer that would not fit in memory when full, before any training.

    TorchRL's buffer storage is allocated at its full size but filled as frames arrive, so a buffer larger than
    the machine's memory is killed (or swaps) only when it fills, hours into the run; this check says so at
    the start, with the largest ``off_policy_memory_size`` that fits.

    :param memory_size: the buffer's frames (BenchMARL's ``off_policy_memory_size``, after the bridge's cap at
        the budget)
    :param frame_bytes: bytes per frame (:func:`replay_frame_bytes`)
    :param total_bytes: physical memory in bytes (:func:`physical_memory_bytes`); ``None``: not checked
    :param share: the largest share of it the buffer may take, in ``(0, 1]``
    :raises ValueError: the full buffer would take more than ``share * total_bytes``
    """
    check_int("off_policy_memory_size", memory_size, 1)
    check_int("frame_bytes", frame_bytes, 1)
    check_real("share", share, 0.0, 1.0, low_open=True)
    if total_bytes is None:
        return
    need, limit = int(memory_size) * int(frame_bytes), share * total_bytes
    if need > limit:
        fits = int(limit // frame_bytes)
        raise ValueError(
            f"off_policy_memory_size={memory_size} frames would make a replay buffer of {need / 2**30:.1f} GiB "
            f"({frame_bytes} bytes per frame), more than {share:.0%} of this machine's {total_bytes / 2**30:.1f} GiB: "
            f"the run would run out of memory when the buffer fills; set off_policy_memory_size <= {fits} per run "
            f"(CLI: --benchmarl off_policy_memory_size={fits}; Python: experiment_overrides / benchmarl_overrides), "
            f"or keep the buffer on disk (buffer_device=disk)"
        )
