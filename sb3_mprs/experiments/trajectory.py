"""One evaluation episode as data: the joint actions of every step, replayable without the model.

A finished learned, BenchMARL or heuristic run keeps ``trajectory.json`` beside its rows
(:func:`record`, called by the runner while the policy is still in memory).  The file holds

- ``episode_seed``: the seed given to ``UAVSearchEnv.reset`` (the run's first evaluation episode),
- ``config``: the resolved :class:`~sb3_mprs.envs.SearchConfig` of the run, every field,
- ``actions``: one list of ``n_uavs`` ints per step (deterministic actions, as in the evaluation),
- ``metrics``: the episode's ``n_found``, ``n_escaped``, ``episode_length`` and ``global_return``.

The env is a deterministic function of its seed and the actions, so :func:`replay` flies the
recorded actions again and gets the same episode; that is how the report draws Fig. 14 without
reloading (or shipping) any model.  :func:`replay` also compares the metrics at the end with the
recorded ones: a difference means the world changed since the run (new dynamics, new config
fields), and :class:`ReplayMismatch` says so instead of drawing a different episode.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_mprs._validation import SEED_MAX, check_int
from sb3_mprs.envs.config import SearchConfig
from sb3_mprs.experiments.storage import DamagedFileError, atomic_write_text, read_json
from sb3_mprs.rollout import record_episode

TRAJECTORY = "trajectory.json"
"""File name of a run's recorded episode (in its run folder)."""
FORMAT = 1
"""Version of the file's layout (``"format"`` key)."""
CHECKED = ("n_found", "n_escaped", "episode_length", "global_return")
"""Metrics a replay must reproduce."""


class ReplayMismatch(ValueError):
    """A replay did not end as recorded (the world changed since the run); the message says how."""


def record(policy: Any, config: SearchConfig, episode_seed: int) -> dict[str, Any]:
    """Fly one episode with ``policy`` (deterministic actions) and return it as trajectory data.

    The episode is :func:`sb3_mprs.rollout.record_episode`'s (the loop :func:`~sb3_mprs.evaluate` uses,
    keeping the joint actions), here as the JSON data of a run's ``trajectory.json``.

    :param policy: a :class:`~sb3_mprs.rollout.Policy` (SB3's ``predict``) or a callable ``local -> actions``
    :param config: the world
    :param episode_seed: seed of ``env.reset``
    :return: the JSON-serialisable trajectory (see the module docs)
    """
    from sb3_mprs.envs.uav_search import UAVSearchEnv

    check_int("episode_seed", episode_seed, 0, SEED_MAX)
    env = UAVSearchEnv(config)
    try:
        episode = record_episode(env, policy, seed=episode_seed, deterministic=True)
        metrics = _metrics(env)
    finally:
        env.close()
    return {
        "format": FORMAT,
        "episode_seed": int(episode_seed),
        "config": dataclasses.asdict(config),
        "actions": episode.actions,
        "metrics": metrics,
    }


def _metrics(env: Any) -> dict[str, Any]:
    m = env.episode_metrics()
    return {
        "n_found": int(m["n_found"]),
        "n_escaped": int(m["n_escaped"]),
        "episode_length": int(m["episode_length"]),
        "global_return": float(m["global_return"]),
    }


def write(path: str | os.PathLike, trajectory: dict[str, Any]) -> Path:
    """Write ``trajectory`` (from :func:`record`) to ``path`` atomically, as compact key-sorted JSON."""
    text = json.dumps(trajectory, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return atomic_write_text(path, text + "\n")


def read(path: str | os.PathLike) -> dict[str, Any]:
    """Read a trajectory file back (``ValueError`` naming the file if its layout is not :data:`FORMAT`)."""
    data = read_json(path, todo="rerun the run it belongs to (delete its folder and rerun reproduce)")
    if not isinstance(data, dict):
        raise DamagedFileError(path, f"holds a JSON {type(data).__name__}, not a trajectory object")
    missing = [k for k in ("format", "episode_seed", "config", "actions", "metrics") if k not in data]
    if missing or data["format"] != FORMAT:
        raise ValueError(
            f"{path} is not a trajectory file of format {FORMAT} (missing {missing}, format {data.get('format')!r})"
        )
    return data


def config_of(trajectory: dict[str, Any]) -> SearchConfig:
    """The recorded world (``ReplayMismatch`` if today's :class:`SearchConfig` no longer accepts it)."""
    try:
        return SearchConfig.from_dict(trajectory["config"])
    except (TypeError, ValueError) as err:
        raise ReplayMismatch(f"the recorded config no longer builds a SearchConfig ({err})") from err


def replay(
    trajectory: dict[str, Any], env: Any | None = None, on_step: Callable[[Any], None] | None = None
) -> dict[str, Any]:
    """Fly the recorded actions again and check that the episode ends as recorded.

    :param trajectory: from :func:`record` or :func:`read`
    :param env: the env to fly (default: a new ``UAVSearchEnv`` of the recorded config); left open
    :param on_step: called with the env after the reset and after every step (e.g. to render)
    :return: the metrics at the end (equal to ``trajectory["metrics"]``)
    :raises ReplayMismatch: the env ended before or after the recorded actions, or with other metrics
    """
    from sb3_mprs.envs.uav_search import UAVSearchEnv

    if env is None:
        env = UAVSearchEnv(config_of(trajectory))
    env.reset(seed=trajectory["episode_seed"])
    if on_step is not None:
        on_step(env)
    agents = env.possible_agents
    actions = trajectory["actions"]
    for i, step in enumerate(actions):
        if not env.agents:
            raise ReplayMismatch(f"the episode ended after {i} steps, {len(actions)} were recorded")
        if len(step) != len(agents):
            raise ReplayMismatch(f"step {i} holds {len(step)} actions, the env has {len(agents)} UAVs")
        env.step(dict(zip(agents, step, strict=True)))
        if on_step is not None:
            on_step(env)
    if env.agents:
        raise ReplayMismatch(f"the episode had not ended after the {len(actions)} recorded steps")
    metrics = _metrics(env)
    recorded = trajectory["metrics"]
    differ = [k for k in CHECKED if not _same(metrics[k], recorded.get(k))]
    if differ:
        got = ", ".join(f"{k} {metrics[k]} (recorded {recorded.get(k)})" for k in differ)
        raise ReplayMismatch(f"the replay ended with {got}")
    return metrics


def render(
    trajectory: dict[str, Any],
    path_gif: str | os.PathLike | None = None,
    path_png: str | os.PathLike | None = None,
    fps: float | None = None,
) -> dict[str, Any]:
    """Replay ``trajectory`` and save a GIF of every step and/or the still of the last step with the paths flown.

    :param trajectory: from :func:`record` or :func:`read`
    :param path_gif: the GIF to write (``None``: not written)
    :param path_png: the PNG still to write (``None``: not written)
    :param fps: GIF frame rate (default: the env's ``metadata["render_fps"]``)
    :return: the episode's metrics (as :func:`replay`)
    :raises ReplayMismatch: as :func:`replay`; nothing is written then
    """
    from sb3_mprs.envs.render import render_frame, save_episode
    from sb3_mprs.envs.uav_search import UAVSearchEnv

    env = UAVSearchEnv(config_of(trajectory))
    frames: list[np.ndarray] = []
    try:
        metrics = replay(trajectory, env, on_step=(lambda e: frames.append(render_frame(e))) if path_gif else None)
        save_episode(env, frames, path_gif=path_gif, path_png=path_png, fps=fps)
    finally:
        env.close()
    return metrics


def _same(a: Any, b: Any) -> bool:
    if isinstance(b, float) or isinstance(a, float):
        return b is not None and math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-9)
    return bool(a == b)
