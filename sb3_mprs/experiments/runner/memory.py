"""The memory the runs of a grid need when they train at once: the replay buffers of its off-policy BenchMARL runs.

An off-policy BenchMARL run keeps every frame it collects, up to ``off_policy_memory_size`` (the bridge caps it at
the budget), and so fills its buffer late: QMIX on 4v6 at 3M agent-steps holds about 13.6 GiB of frames at its end,
MASAC with ``critic_input="observations"`` about 5.7 GiB
(:func:`~sb3_mprs.baselines.benchmarl_bridge.benchmarl_replay_bytes`). The bridge refuses a buffer that alone would
not fit (:func:`~sb3_mprs.baselines.benchmarl_bridge.budget.check_replay_memory`), but two runs that each fit may not
fit together: with ``--workers 2``, two QMIX runs would need 27 GiB, and the machine would kill one of them for
memory near its end, hours in. The local backend therefore starts a run only while the buffers of the runs it
trains, that one included, stay within :data:`~sb3_mprs.baselines.benchmarl_bridge.budget.REPLAY_MEMORY_SHARE` of
the machine's memory (:func:`next_run`): a run that does not fit waits for one to finish, and the runs after it
that fit (the SB3 runs, whose rollout buffers are small) go first. A run always starts when nothing else trains.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from sb3_mprs.baselines.benchmarl_bridge.budget import REPLAY_MEMORY_SHARE, physical_memory_bytes
from sb3_mprs.experiments.spec import RunSpec


def memory_limit(share: float = REPLAY_MEMORY_SHARE) -> int | None:
    """Bytes the buffers of the runs trained at once may take: ``share`` of the machine's memory (``None``: unknown)."""
    total = physical_memory_bytes()
    return None if total is None else int(share * total)


def replay_bytes(runs: Sequence[RunSpec]) -> dict[str, int]:
    """Bytes of each BenchMARL run's replay buffer when full, by run id (the runs of other kinds: left out).

    A run whose size cannot be worked out here (BenchMARL not installed, a buffer too large alone, a bad override)
    is left out too: it fails on its own when it starts, with that message, as before.
    """
    from sb3_mprs.experiments.methods import BENCHMARL

    runs = [r for r in runs if r.cooperative is None and r.method_info.kind is BENCHMARL]
    if not runs:
        return {}
    from sb3_mprs.baselines import benchmarl_bridge

    if not benchmarl_bridge.benchmarl_available():
        return {}
    need: dict[str, int] = {}
    for run in runs:
        try:
            need[run.run_id] = benchmarl_bridge.benchmarl_replay_bytes(
                run.method,
                run.search_config(),
                run.budget,
                experiment_overrides=dict(run.benchmarl_overrides) or None,
                critic_input=str(dict(run.benchmarl_task_overrides).get("critic_input", "state")),
            )
        except (TypeError, ValueError):
            continue
    return {k: v for k, v in need.items() if v > 0}


def next_run(
    queue: Sequence[RunSpec], running: Sequence[str], need: Mapping[str, int], limit: int | None
) -> int | None:
    """The index in ``queue`` of the first run that may start beside the ``running`` ones (run ids), or ``None``.

    A run may start when nothing runs, when it needs no buffer (absent from ``need``, bytes by run id), or when its
    buffer and those of the running runs stay within ``limit`` (``None``: no limit).
    """
    if not queue:
        return None
    if not running or limit is None:
        return 0
    used = sum(need.get(run_id, 0) for run_id in running)
    for index, run in enumerate(queue):
        own = need.get(run.run_id, 0)
        if own == 0 or used + own <= limit:
            return index
    return None


def wait_line(run: RunSpec, running: Sequence[str], need: Mapping[str, int], limit: int) -> str:
    """The line said when ``run`` waits for memory."""
    gib = 2**30
    held = " + ".join(f"{need[r] / gib:.1f} GiB ({r})" for r in running if need.get(r, 0))
    return (
        f"{run.run_id} waits for memory: its replay buffer needs {need[run.run_id] / gib:.1f} GiB when full, beside "
        f"{held} of the runs in training, over {limit / gib:.1f} GiB ({REPLAY_MEMORY_SHARE:.0%} of this machine's "
        f"memory); it starts when one of them finishes"
    )
